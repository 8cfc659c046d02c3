tasks:
- vmas/balance
algorithms:
- maddpg
- masac
- iddpg
variants:
- coalition: none
seeds:
- 0
experiment: cpu
algorithm_experiments: {}
overrides:
- experiment.off_policy_n_optimizer_steps=500
- experiment.lr=0.001
task_overrides: {}
checkpoint_interval: 30000
num_cpus: 1
num_gpus: 0
name: offpolicy-steps500-lr1e-3
