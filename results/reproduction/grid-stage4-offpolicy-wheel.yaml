# Issue 9, main grid, stage 4d: the wheel rows of grid-stage4.yaml for the three off-policy
# actor-critics (same settings, so the same run ids), committed once they were done while the
# rest of stage 4 trains on. They use cpu-offpolicy, tuned in stage 3 with the label off and
# frozen before stage 4 started.
name: reproduction-stage4-offpolicy-wheel
experiment: cpu
algorithm_experiments: {maddpg: cpu-offpolicy, iddpg: cpu-offpolicy, masac: cpu-offpolicy}
tasks: [vmas/wheel]
algorithms: [iddpg, maddpg, masac]
variants: [none, c]
seeds: [0, 1, 2]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
