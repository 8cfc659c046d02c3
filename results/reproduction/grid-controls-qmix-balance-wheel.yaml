# Issue 9, controls (Table 2 and beyond) on balance and wheel, whose default layout is
# contiguous:2: aggregate only (a), label and aggregate (ca), the label one-hot (c1h), the
# one-hot agent ID (id), and a meaningless label of the same sizes (cshuf: roundrobin:2 pairs
# agents 0&2 and 1&3, where the default pairs 0&1 and 2&3). The none and c cells come from the
# main grid. 2 tasks x 5 variants x 3 seeds = 30 runs.
name: reproduction-controls-qmix-balance-wheel
experiment: cpu
tasks: [vmas/balance, vmas/wheel]
algorithms: [qmix]
variants:
  - a
  - ca
  - {coalition: c, encoding: onehot, name: "c1h-{algorithm}"}
  - id
  - {coalition: c, layout: "roundrobin:2", name: "cshuf-{algorithm}"}
seeds: [0, 1, 2]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
