# collab-marl's 3D quadrotor swarm (src/collabmarl/scenarios/drones.py), a VMAS scenario on
# VMAS's own 12-state Drone dynamics. The defaults live here; the scenario has the same ones.
max_steps: 100
n_agents: 4
n_targets: 2
arena: 1.0
ceiling: 2.0
shaping: 10.0
crash_penalty: 10.0
thrust_range: 2.0
torque_range: 0.002
