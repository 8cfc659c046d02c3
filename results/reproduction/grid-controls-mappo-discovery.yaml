# Issue 9, controls (Table 2 and beyond) on discovery, whose default layout is contiguous:3
# ([0,0,1,1,2]): aggregate only (a), label and aggregate (ca), the label one-hot (c1h), the
# one-hot agent ID (id), and a meaningless label of the same sizes (cshuf: roundrobin:3,
# [0,1,2,0,1]: coalitions of 2, 2 and 1 with other members). The none and c cells come from the
# main grid. 1 task x 5 variants x 3 seeds = 15 runs.
name: reproduction-controls-mappo-discovery
experiment: cpu
tasks: [vmas/discovery]
algorithms: [mappo]
variants:
  - a
  - ca
  - {coalition: c, encoding: onehot, name: "c1h-{algorithm}"}
  - id
  - {coalition: c, layout: "roundrobin:3", name: "cshuf-{algorithm}"}
seeds: [0, 1, 2]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
