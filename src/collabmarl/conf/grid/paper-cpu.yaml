# The paper's grid on the cpu preset (180k frames a run), one seed: 4 tasks x 7 algorithms x
# {baseline, COLLAB} x 1 seed = 56 runs, two at a time on 2 cores. Two at a time, the runs of
# results/reproduction/ took 2-5 minutes (MAPPO, VDN) to 6-15 (IPPO, QMIX) on balance, discovery
# and wheel, 7-13 on passage, and the off-policy actor-critics 7-15 on balance.
name: paper-cpu
experiment: cpu
# Under cpu, MADDPG and MASAC do not learn balance in 180k frames; cpu-offpolicy, tuned with the
# label off (results/reproduction/offpolicy-tuning/README.md), is the preset they learn under.
algorithm_experiments: {maddpg: cpu-offpolicy, iddpg: cpu-offpolicy, masac: cpu-offpolicy}
tasks: [vmas/balance, vmas/discovery, vmas/passage, vmas/wheel]
algorithms: [ippo, mappo, maddpg, iddpg, vdn, qmix, masac]
variants: [none, c]
seeds: [0]
# Every 5 of the 30 batches: a crash loses at most 5 batches (under a minute to ~3 minutes here).
checkpoint_interval: 30000
# Each run's score: 100 deterministic episodes of its final policy, once it is trained.
evaluate_episodes: 100
# A finished run keeps its final checkpoint only: an off-policy one holds its replay buffer.
keep_checkpoints: final
resources: {num_cpus: 1, num_gpus: 0}
