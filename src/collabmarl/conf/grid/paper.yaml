# The paper's grid at BenchMARL's defaults (3M frames a run): 4 tasks x 7 algorithms x
# {baseline, COLLAB} x 3 seeds = 168 runs. At 2 to 7.5 hours a run on a 2-core machine, that is
# 340 to 1,260 machine-hours: a cluster job; see docs/sweeps.md for running it on Ray. The paper
# does not say how many seeds it used; 3 is a choice.
name: paper
experiment: paper
tasks: [vmas/balance, vmas/discovery, vmas/passage, vmas/wheel]
algorithms: [ippo, mappo, maddpg, iddpg, vdn, qmix, masac]
variants: [none, c]
seeds: [0, 1, 2]
# Every 20 of the 500 batches (4%): a crash loses at most 5 to 18 minutes of a run here.
checkpoint_interval: 120000
# Each run's score: 100 deterministic episodes of its final policy, once it is trained.
evaluate_episodes: 100
# A finished run keeps its final checkpoint only: an off-policy one holds its replay buffer.
keep_checkpoints: final
resources: {num_cpus: 1, num_gpus: 0}
