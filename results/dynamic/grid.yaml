# Issue 12: MAPPO with no label, the static default label (C-), labels from structural entropy
# during training (SE-) and their control (SHUFFLE-: the same coalition sizes dealt at random), on
# balance, discovery and wheel, 3 seeds: 36 runs on the cpu preset (180k frames). The none and c
# runs are those of results/reproduction (same run ids), copied in rather than trained again.
name: dynamic-labels
experiment: cpu
tasks: [vmas/balance, vmas/discovery, vmas/wheel]
algorithms: [mappo]
variants: [none, c, se, shuffle]
seeds: [0, 1, 2]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
