# Issue 35, section 3.1: the paper's top wheel score (C-QMIX 1.00 against QMIX 0.92, Table 1)
# against budget. QMIX with no label and with the raw label (c), on the cpu preset that
# results/budget/ ran QMIX with on balance; only max_n_frames changes, to 3M frames (500
# iterations of 6,000, BenchMARL's default budget), scored at 180k, 480k, 960k, 1.98M and 3M.
# A checkpoint every 60k frames hits each. 1 task x 2 variants x 5 seeds = 10 runs.
name: wheel-qmix
experiment: cpu
tasks: [vmas/wheel]
algorithms: [qmix]
variants: [none, c]
seeds: [0, 1, 2, 3, 4]
overrides: [experiment.max_n_frames=3000000]
checkpoint_interval: 60000
# Each kept checkpoint is evaluated on the same 100 deterministic episodes; the others are
# pruned as the run trains (a QMIX checkpoint holds its 300k-frame replay buffer).
keep_checkpoints: [180000, 480000, 960000, 1980000, 3000000]
evaluate_episodes: 100
resources: {num_cpus: 1, num_gpus: 0}
