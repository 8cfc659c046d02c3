# collab-marl's 3D quadrotor swarm (src/collabmarl/scenarios/drones.py), a VMAS scenario on
# VMAS's own 12-state Drone dynamics. The defaults live here; the scenario has the same ones.
max_steps: 100
n_agents: 4
n_targets: 2
arena: 1.0
ceiling: 2.0
shaping: 10.0
crash_penalty: 10.0
# attitude: actions command climb rate, roll, pitch and yaw rate through an inner loop;
# motor: raw thrust offset and body torques (random actions crash within 20-35 steps).
control: attitude
max_climb: 0.5      # m/s, attitude mode
max_tilt: 15.0      # degrees, attitude mode
max_yaw_rate: 1.0   # rad/s, attitude mode
thrust_range: 2.0   # motor mode
torque_range: 0.002 # motor mode
