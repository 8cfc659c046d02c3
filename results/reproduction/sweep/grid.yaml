tasks:
- vmas/discovery
algorithms:
- qmix
variants:
- coalition: a
- coalition: ca
- coalition: c
  encoding: onehot
  name: c1h-{algorithm}
- coalition: id
- coalition: c
  layout: roundrobin:3
  name: cshuf-{algorithm}
seeds:
- 0
- 1
- 2
experiment: cpu
algorithm_experiments: {}
overrides: []
task_overrides: {}
checkpoint_interval: 30000
num_cpus: 1
num_gpus: 0
name: reproduction-controls-qmix-discovery
