tasks:
- vmas/balance
- vmas/discovery
- vmas/wheel
- vmas/passage
algorithms:
- vdn
- iddpg
- maddpg
- masac
variants:
- coalition: none
- coalition: c
seeds:
- 0
- 1
- 2
experiment: cpu
algorithm_experiments:
  maddpg: cpu-offpolicy
  iddpg: cpu-offpolicy
  masac: cpu-offpolicy
overrides: []
task_overrides: {}
checkpoint_interval: 30000
num_cpus: 1
num_gpus: 0
name: reproduction-stage4
