# Issue 26, the label's effect against budget on wheel, where nothing learns in 180k frames.
# The same three MAPPO variants and cpu preset as grid-balance-discovery.yaml, to 3M frames
# (500 iterations, BenchMARL's default budget), scored at 180k, 480k, 960k, 1.98M and 3M; a
# checkpoint every 60k frames hits each. 1 task x 3 variants x 3 seeds = 9 runs.
name: budget-wheel
experiment: cpu
tasks: [vmas/wheel]
algorithms: [mappo]
variants:
  - none
  - c
  - {coalition: c, encoding: onehot, name: "c1h-{algorithm}"}
seeds: [0, 1, 2]
overrides: [experiment.max_n_frames=3000000]
checkpoint_interval: 60000
# Each kept checkpoint is evaluated on the same 100 deterministic episodes; the others go.
keep_checkpoints: [180000, 480000, 960000, 1980000, 3000000]
evaluate_episodes: 100
resources: {num_cpus: 1, num_gpus: 0}
