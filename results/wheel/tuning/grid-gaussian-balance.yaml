# Issue 35, section 2: does the wheel candidate (the plain Gaussian policy) change how MAPPO does
# on balance? One seed, 480k frames, scored on 100 episodes as results/budget/ scored its
# mappo_balance_s0 run (the cpu preset, TanhNormal) at 480k frames. A check, not a tuning run.
name: wheel-tune-gaussian-balance
experiment: cpu
tasks: [vmas/balance]
algorithms: [mappo]
variants: [{coalition: none, name: "{algorithm}-gaussian"}]
seeds: [0]
overrides: [experiment.max_n_frames=480000, algorithm.use_tanh_normal=false]
checkpoint_interval: 60000
keep_checkpoints: [180000, 480000]
evaluate_episodes: 100
resources: {num_cpus: 1, num_gpus: 0}
