# Issue 9, stage 3: one candidate for the off-policy actor-critics' preset, on balance with the
# label OFF only (tuning never sees the treatment). The cpu preset gives an off-policy run 3,000
# optimiser steps (30 batches x 100); BenchMARL's own ratio is 1,000 steps per 6,000 frames.
# Candidate: steps500-lr1e-3. Compare with learnability/ (the cpu preset as is), pick, freeze as
# conf/experiment/cpu-offpolicy.yaml, then run the main grid's four other algorithms.
name: offpolicy-steps500-lr1e-3
experiment: cpu
tasks: [vmas/balance]
algorithms: [maddpg, masac, iddpg]
variants: [none]
seeds: [0]
overrides: [experiment.off_policy_n_optimizer_steps=500, experiment.lr=0.001]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
