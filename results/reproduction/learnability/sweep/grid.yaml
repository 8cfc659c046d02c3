tasks:
- vmas/balance
- vmas/wheel
algorithms:
- qmix
- ippo
- vdn
- maddpg
- iddpg
- masac
variants:
- coalition: none
seeds:
- 0
experiment: cpu
overrides: []
task_overrides: {}
checkpoint_interval: 30000
num_cpus: 1
num_gpus: 0
name: learnability
