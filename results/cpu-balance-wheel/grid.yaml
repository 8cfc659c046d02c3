# A small real comparison on this 2-core CPU: MAPPO vs C-MAPPO (default coalition layouts),
# cpu preset (180k frames a run), 3 seeds, on balance and wheel: 12 runs, two at a time.
name: cpu-balance-wheel
experiment: cpu
tasks: [vmas/balance, vmas/wheel]
algorithms: [mappo]
variants: [none, c]
seeds: [0, 1, 2]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
