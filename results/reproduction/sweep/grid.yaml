tasks:
- vmas/balance
- vmas/discovery
- vmas/wheel
- vmas/passage
algorithms:
- qmix
- mappo
- ippo
variants:
- coalition: none
- coalition: c
seeds:
- 0
- 1
- 2
experiment: cpu
overrides: []
task_overrides: {}
checkpoint_interval: 30000
num_cpus: 1
num_gpus: 0
name: reproduction-stage1
