# Issue 9, main grid, stage 4a: the VDN rows of grid-stage4.yaml (same settings, so the same
# run ids), trained first because VDN runs take minutes where the off-policy actor-critics take
# tens of minutes. VDN keeps the cpu preset, as QMIX did in stage 2. Its seed-0 balance and wheel
# runs are those of learnability/ (same run ids), copied in.
name: reproduction-stage4-vdn
experiment: cpu
tasks: [vmas/balance, vmas/discovery, vmas/wheel, vmas/passage]
algorithms: [vdn]
variants: [none, c]
seeds: [0, 1, 2]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
