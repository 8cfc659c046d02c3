"""``drones``: a 3D quadrotor swarm covering targets in the air, a VMAS scenario on CPU.

It stands in for the paper's OmniDrones demo (Isaac Sim, RTX GPU). Each agent flies VMAS's own
12-state quadrotor (:class:`vmas.simulator.dynamics.drone.Drone`: roll, pitch, yaw, their rates,
3D velocity and 3D position), driven by a collective thrust and three body torques.

Control modes (``control=``), as in PyFlyt's flight modes and OmniDrones' controllers:

- ``attitude`` (default): the four actions in [-1, 1] command a climb rate
  (``max_climb`` m/s), roll and pitch angles (``max_tilt`` degrees) and a yaw rate
  (``max_yaw_rate`` rad/s). An inner loop that runs every step turns them into thrust and
  torques: a rate set-point toward the commanded angle, ``w* = (angle* - angle) / tau``, and
  the torque ``I * k * (w* - w) / dt`` that closes a fraction ``k`` of the rate error in one step;
  the thrust ``m * (g + k * (v_z* - v_z) / dt) / (cos(roll) cos(pitch))`` does the same for the
  climb rate. A zero action hovers. Under random actions a drone still drifts, but it does not
  flip, so exploration does not end every episode within a few steps.
- ``motor``: the raw dynamics: a thrust offset from hover (``thrust_range``) and body torques
  (``torque_range``). Random actions crash every episode, within 20 to 35 steps on average
  (``benchmarks/drones_exploration.py``).

How z is represented: VMAS's physics is 2D. Drone dynamics turn the commanded attitude into
x-y forces for VMAS's engine (so collisions and walls still work in the plane), and integrate
altitude z and its rate in their own state (``drone_state[:, 11]`` and ``[:, 8]``). The 3D
position of an agent is therefore ``(state.pos, drone_state z)``; :meth:`Scenario.positions_3d`
returns it for the renderer and for the entropy toolkit.

Task: ``n_agents`` drones (default 4) start at low altitude; ``n_targets`` points in the air
(default 2) must each be reached. The shared reward is ``shaping * (D_{t-1} - D_t)`` where
``D = sum_k min_i ||p_i - g_k||`` (3D distances), minus ``crash_penalty`` when a drone hits the
ground, climbs above ``ceiling`` or tilts past 30 degrees, which ends the episode.
"""

from __future__ import annotations

from typing import Any

import torch
from vmas.simulator.core import Agent, Landmark, Sphere, World
from vmas.simulator.dynamics.drone import Drone
from vmas.simulator.scenario import BaseScenario
from vmas.simulator.utils import Color, ScenarioUtils

__all__ = ["Scenario"]


class Scenario(BaseScenario):
    """The ``drones`` scenario; kwargs: n_agents, n_targets, arena, ceiling, shaping,
    crash_penalty, control, max_climb, max_tilt, max_yaw_rate (attitude mode), thrust_range,
    torque_range (motor mode)."""

    CONTROLS = ("attitude", "motor")
    TILT_TAU = 0.3
    """Seconds over which the attitude loop asks to close an angle error."""
    STEP_GAIN = 0.5
    """Fraction of a rate error the inner loop closes in one step (stable for 0 < k < 2)."""

    def make_world(self, batch_dim: int, device: torch.device, **kwargs: Any) -> World:
        self.n_agents = int(kwargs.pop("n_agents", 4))
        self.n_targets = int(kwargs.pop("n_targets", 2))
        self.arena_half = float(kwargs.pop("arena", 1.0))
        self.ceiling = float(kwargs.pop("ceiling", 2.0))
        self.shaping = float(kwargs.pop("shaping", 10.0))
        self.crash_penalty = float(kwargs.pop("crash_penalty", 10.0))
        self.control = str(kwargs.pop("control", "attitude"))
        self.max_climb = float(kwargs.pop("max_climb", 0.5))
        self.max_tilt = float(kwargs.pop("max_tilt", 15.0))
        self.max_yaw_rate = float(kwargs.pop("max_yaw_rate", 1.0))
        thrust = float(kwargs.pop("thrust_range", 2.0))
        torque = float(kwargs.pop("torque_range", 0.002))
        ScenarioUtils.check_kwargs_consumed(kwargs)
        if self.n_agents < 1 or self.n_targets < 1:
            raise ValueError(
                f"n_agents={self.n_agents} and n_targets={self.n_targets} must be >= 1"
            )
        if self.control not in self.CONTROLS:
            raise ValueError(f"control={self.control!r} is unknown; use one of {self.CONTROLS}")
        if not 0 < self.max_tilt < 30:
            raise ValueError(f"max_tilt={self.max_tilt} must be in (0, 30) degrees (30 crashes)")
        u_range = [thrust, torque, torque, torque] if self.control == "motor" else [1.0] * 4
        self.viewer_zoom = 1.1
        self.plot_grid = True

        world = World(batch_dim, device, substeps=2,
                      x_semidim=self.arena_half, y_semidim=self.arena_half)  # fmt: skip
        for i in range(self.n_agents):
            world.add_agent(
                Agent(
                    name=f"agent_{i}",
                    shape=Sphere(0.05),
                    collide=True,
                    u_range=u_range,
                    u_multiplier=[1.0, 1.0, 1.0, 1.0],
                    action_size=4,
                    dynamics=Drone(world, integration="rk4"),
                )
            )
        self.targets = []
        for k in range(self.n_targets):
            target = Landmark(name=f"target_{k}", shape=Sphere(0.06), collide=False,
                              color=Color.GREEN)  # fmt: skip
            world.add_landmark(target)
            self.targets.append(target)
        self.target_z = torch.zeros(batch_dim, self.n_targets, device=device)
        self.distance = torch.zeros(batch_dim, device=device)
        self.crashed = torch.zeros(batch_dim, dtype=torch.bool, device=device)
        return world

    def reset_world_at(self, env_index: int | None = None) -> None:
        half = self.arena_half * 0.8
        ScenarioUtils.spawn_entities_randomly(
            self.world.agents + self.targets, self.world, env_index,
            min_dist_between_entities=0.15, x_bounds=(-half, half), y_bounds=(-half, half),
        )  # fmt: skip
        shape = (self.world.batch_dim,) if env_index is None else (1,)
        for agent in self.world.agents:
            z0 = 0.6 + 0.4 * torch.rand(shape, device=self.world.device)
            if env_index is None:
                agent.dynamics.drone_state[:, 11] = z0
            else:
                agent.dynamics.drone_state[env_index, 11] = z0[0]
        tz = 0.8 + 0.8 * torch.rand((*shape, self.n_targets), device=self.world.device)
        if env_index is None:
            self.target_z[:] = tz
        else:
            self.target_z[env_index] = tz[0]
        d = self._coverage_distance()
        if env_index is None:
            self.distance[:] = d
            self.crashed[:] = False
        else:
            self.distance[env_index] = d[env_index]
            self.crashed[env_index] = False

    def process_action(self, agent: Agent) -> None:
        """In ``attitude`` mode, turn the commands into the thrust offset and body torques that
        VMAS's ``Drone`` takes (see the module docstring); ``motor`` actions pass through."""
        if self.control == "motor":
            return
        dynamics = agent.dynamics
        state = dynamics.drone_state
        command = agent.action.u
        dt, k, tilt = self.world.dt, self.STEP_GAIN, self.max_tilt * torch.pi / 180
        rate_target = torch.stack(
            [(command[:, 1] * tilt - state[:, 0]) / self.TILT_TAU,
             (command[:, 2] * tilt - state[:, 1]) / self.TILT_TAU,
             command[:, 3] * self.max_yaw_rate], -1,
        )  # fmt: skip
        inertia = torch.tensor(
            [dynamics.I_xx, dynamics.I_yy, dynamics.I_zz], device=self.world.device
        )
        torque = inertia * k * (rate_target - state[:, 3:6]) / dt
        climb = k * (command[:, 0] * self.max_climb - state[:, 8]) / dt
        lift = torch.cos(state[:, 0]) * torch.cos(state[:, 1])
        mass = agent.mass
        thrust = mass * (dynamics.g + climb) / lift - mass * dynamics.g  # Drone adds m g back
        agent.action.u = torch.cat([thrust.unsqueeze(-1), torque], -1)

    def positions_3d(self) -> torch.Tensor:
        """3D positions ``[batch, n_agents, 3]``: x, y from VMAS, z from the Drone dynamics."""
        return torch.stack(
            [torch.cat([a.state.pos, a.dynamics.drone_state[:, 11:12]], -1)
             for a in self.world.agents], 1,
        )  # fmt: skip

    def velocities_3d(self) -> torch.Tensor:
        """3D velocities ``[batch, n_agents, 3]``."""
        return torch.stack(
            [torch.cat([a.state.vel, a.dynamics.drone_state[:, 8:9]], -1)
             for a in self.world.agents], 1,
        )  # fmt: skip

    def targets_3d(self) -> torch.Tensor:
        """3D target points ``[batch, n_targets, 3]``."""
        xy = torch.stack([t.state.pos for t in self.targets], 1)
        return torch.cat([xy, self.target_z.unsqueeze(-1)], -1)

    def _coverage_distance(self) -> torch.Tensor:
        gaps = torch.cdist(self.targets_3d(), self.positions_3d())  # [batch, targets, agents]
        return gaps.min(-1).values.sum(-1)

    def reward(self, agent: Agent) -> torch.Tensor:
        if agent is self.world.agents[0]:
            d = self._coverage_distance()
            self.step_reward = self.shaping * (self.distance - d)
            self.distance = d
            z = self.positions_3d()[..., 2]
            flipped = torch.stack([a.dynamics.needs_reset() for a in self.world.agents], -1)
            self.crashed = (z < 0).any(-1) | (z > self.ceiling).any(-1) | flipped.any(-1)
            self.step_reward = self.step_reward - self.crash_penalty * self.crashed
        return self.step_reward

    def observation(self, agent: Agent) -> torch.Tensor:
        state = agent.dynamics.drone_state
        own = torch.cat([agent.state.pos, state[:, 11:12]], -1)
        rel_targets = (self.targets_3d() - own.unsqueeze(1)).flatten(1)
        others = self.positions_3d()
        index = self.world.agents.index(agent)
        rel_others = torch.cat([others[:, :index], others[:, index + 1 :]], 1) - own.unsqueeze(1)
        return torch.cat(
            [state[:, 0:6], agent.state.vel, state[:, 8:9], own, rel_targets,
             rel_others.flatten(1)], -1,
        )  # fmt: skip

    def done(self) -> torch.Tensor:
        return self.crashed

    def info(self, agent: Agent) -> dict[str, torch.Tensor]:
        return {"coverage_distance": self.distance, "altitude": agent.dynamics.drone_state[:, 11]}
