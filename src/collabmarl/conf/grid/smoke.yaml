# Seconds a run: 2 tasks x 1 algorithm x 2 variants x 1 seed on the smoke preset (tests, benchmark).
name: smoke
experiment: smoke
tasks: [vmas/balance, vmas/wheel]
algorithms: [mappo]
variants: [none, c]
seeds: [0]
# Smoke is one batch of 200 frames: checkpoint every batch.
checkpoint_interval: 200
resources: {num_cpus: 1, num_gpus: 0}
