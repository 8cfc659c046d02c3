# The paper's grid on the cpu preset (180k frames a run), one seed: 4 tasks x 7 algorithms x
# {baseline, COLLAB} x 1 seed = 56 runs, two at a time on 2 cores. See the README for the estimate.
name: paper-cpu
experiment: cpu
tasks: [vmas/balance, vmas/discovery, vmas/passage, vmas/wheel]
algorithms: [ippo, mappo, maddpg, iddpg, vdn, qmix, masac]
variants: [none, c]
seeds: [0]
# 5 batches of 6000 frames: a crash loses at most a few minutes of a run.
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
