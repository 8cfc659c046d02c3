# The cpu preset for the continuous off-policy actor-critics (MADDPG, IDDPG, MASAC): 500
# optimiser steps per batch of 6,000 frames at lr 1e-3, where cpu gives 100 at 3e-4. Tuned on
# balance with the label off, one seed, against two other candidates, then frozen
# (results/reproduction/offpolicy-tuning/README.md). Under cpu, MADDPG and MASAC do not learn
# balance in 180k frames.
defaults:
  - cpu
  - _self_

lr: 0.001
off_policy_n_optimizer_steps: 500
