# Is the 3D drone task learnable on this 2-core CPU? MAPPO vs C-MAPPO (default layout,
# contiguous:2: two coalitions of two drones for the two targets), cpu preset (180k frames a
# run), 3 seeds: 6 runs, two at a time.
name: cpu-drones
experiment: cpu
tasks: [vmas/drones]
algorithms: [mappo]
variants: [none, c]
seeds: [0, 1, 2]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
