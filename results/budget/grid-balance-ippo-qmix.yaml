# Issue 26, section 3: the paper's other highlighted algorithms against budget, on balance. IPPO
# and QMIX without a label and with the raw label (c), on the cpu preset frozen as
# results/reproduction ran them; only max_n_frames changes, to 960k (160 iterations of 6,000
# frames), scored at 180k, 480k and 960k like grid-balance-discovery.yaml. 2 algorithms x
# 2 variants x 5 seeds = 20 runs.
name: budget-balance-ippo-qmix
experiment: cpu
tasks: [vmas/balance]
algorithms: [ippo, qmix]
variants: [none, c]
seeds: [0, 1, 2, 3, 4]
overrides: [experiment.max_n_frames=960000]
checkpoint_interval: 60000
# Each kept checkpoint is evaluated on the same 100 deterministic episodes; the others go.
keep_checkpoints: [180000, 480000, 960000]
evaluate_episodes: 100
resources: {num_cpus: 1, num_gpus: 0}
