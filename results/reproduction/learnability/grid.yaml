# Issue 9, step 1: does every algorithm learn under the cpu preset, with no label? One seed on
# balance and on wheel. MAPPO was checked before (results/cpu-balance-wheel/), so it is not here.
# Each of these runs is also a cell of the main grid (same run id), and is reused there.
name: learnability
experiment: cpu
tasks: [vmas/balance, vmas/wheel]
algorithms: [qmix, ippo, vdn, maddpg, iddpg, masac]
variants: [none]
seeds: [0]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
