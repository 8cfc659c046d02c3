# Issue 26, the label's effect against budget. MAPPO without a label, with the raw label (c) and
# with the one-hot label (c1h), on the cpu preset frozen as results/reproduction ran it; only
# max_n_frames changes, from 180k to 960k (160 iterations of 6,000 frames). A checkpoint every
# 60k frames hits every budget the study scores (180k, 480k, 960k). 2 tasks x 3 variants x
# 5 seeds = 30 runs.
name: budget-balance-discovery
experiment: cpu
tasks: [vmas/balance, vmas/discovery]
algorithms: [mappo]
variants:
  - none
  - c
  - {coalition: c, encoding: onehot, name: "c1h-{algorithm}"}
seeds: [0, 1, 2, 3, 4]
overrides: [experiment.max_n_frames=960000]
checkpoint_interval: 60000
# Each kept checkpoint is evaluated on the same 100 deterministic episodes; the others go.
keep_checkpoints: [180000, 480000, 960000]
evaluate_episodes: 100
resources: {num_cpus: 1, num_gpus: 0}
