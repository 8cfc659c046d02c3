# Issue 9, main grid, stage 1: the paper's three highlighted algorithms (QMIX, MAPPO, IPPO) on its
# four tasks, baseline and C-variant (default coalition layouts), 3 seeds: 72 runs on the cpu
# preset (180k frames). The MAPPO runs are the ones committed in results/cpu-balance-wheel and
# results/cpu-discovery-passage (same run ids), copied in rather than trained again.
name: reproduction-stage1
experiment: cpu
tasks: [vmas/balance, vmas/discovery, vmas/wheel, vmas/passage]
algorithms: [qmix, mappo, ippo]
variants: [none, c]
seeds: [0, 1, 2]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
