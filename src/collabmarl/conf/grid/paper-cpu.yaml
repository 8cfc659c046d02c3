# The paper's grid on the cpu preset (180k frames a run), one seed: 4 tasks x 7 algorithms x
# {baseline, COLLAB} x 1 seed = 56 runs, two at a time on 2 cores: an estimated 3.5 to 4.5 hours
# on an idle 2-core machine, two thirds of it on passage (see the README).
name: paper-cpu
experiment: cpu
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
