# Issue 35, section 2: a MAPPO preset for wheel, tuned with the label off on seeds that no study
# uses. Candidate "gaussian": a plain Gaussian policy (use_tanh_normal false); VMAS clamps actions to their range.
# Everything else is the cpu preset; 1M frames, scored at 480k, 960k and 1.002M on 100 episodes.
name: wheel-tune-gaussian
experiment: cpu
tasks: [vmas/wheel]
algorithms: [mappo]
variants: [{coalition: none, name: "{algorithm}-gaussian"}]
seeds: [100, 101, 102]
overrides: [experiment.max_n_frames=1002000, algorithm.use_tanh_normal=false]
checkpoint_interval: 6000
keep_checkpoints: [480000, 960000]
evaluate_episodes: 100
resources: {num_cpus: 1, num_gpus: 0}
