# Issue 35, section 3.2: MAPPO with no label, the raw label (c) and the one-hot label (c1h) on
# wheel to 3M frames, scored at 180k, 480k, 960k, 1.98M and 3M. The preset is frozen: cpu plus
# a plain Gaussian policy (algorithm.use_tanh_normal=false; VMAS clamps the actions), chosen with
# the label off on seeds 100-102 against a scale floor of 0.1, an entropy bonus of 1e-3 and
# lr 5e-5 (results/wheel/README.md, "Tuning"). Under cpu with BenchMARL's tanh-normal policy,
# 8 of 10 wheel runs diverged (docs/stack.md). 1 task x 3 variants x 5 seeds = 15 runs.
name: wheel-mappo
experiment: cpu
tasks: [vmas/wheel]
algorithms: [mappo]
variants:
  - none
  - c
  - {coalition: c, encoding: onehot, name: "c1h-{algorithm}"}
seeds: [0, 1, 2, 3, 4]
overrides: [experiment.max_n_frames=3000000, algorithm.use_tanh_normal=false]
checkpoint_interval: 60000
keep_checkpoints: [180000, 480000, 960000, 1980000, 3000000]
evaluate_episodes: 100
resources: {num_cpus: 1, num_gpus: 0}
