# Issue 9, main grid, stage 4: the other four algorithms on the paper's four tasks, baseline and
# C-variant (default coalition layouts), 3 seeds: 96 runs. VDN keeps the cpu preset, as QMIX
# did in stage 2; the continuous off-policy actor-critics use cpu-offpolicy, tuned in stage 3
# (offpolicy-tuning/) with the label off and frozen before this grid started. VDN's seed-0
# balance and wheel runs are those of learnability/ (same run ids), copied in.
name: reproduction-stage4
experiment: cpu
algorithm_experiments: {maddpg: cpu-offpolicy, iddpg: cpu-offpolicy, masac: cpu-offpolicy}
tasks: [vmas/balance, vmas/discovery, vmas/wheel, vmas/passage]
algorithms: [vdn, iddpg, maddpg, masac]
variants: [none, c]
seeds: [0, 1, 2]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
