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
- experiment.off_policy_n_optimizer_steps=1000
- experiment.lr=0.0001
task_overrides: {}
checkpoint_interval: 30000
num_cpus: 1
num_gpus: 0
name: offpolicy-steps1000-lr1e-4
