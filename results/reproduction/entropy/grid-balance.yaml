# Issue 9, stage 6 (structural entropy against return): MAPPO and C-MAPPO on balance, seeds 0-2,
# trained again with the main grid's overrides (so the same run ids), because the committed
# runs of the main grid keep no checkpoints and collab entropy needs the final policy. The
# retrained runs go to a scratch folder; only the entropy tables are committed.
name: reproduction-entropy-balance
experiment: cpu
tasks: [vmas/balance]
algorithms: [mappo]
variants: [none, c]
seeds: [0, 1, 2]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
