# Issue 35, section 2: a MAPPO preset for wheel, tuned with the label off on seeds that no study
# uses. Candidate "scale01": the scale's floor raised from 0.01 to 0.1 (scale_mapping biased_softplus_1.0_0.1).
# Everything else is the cpu preset; 1M frames, scored at 480k, 960k and 1.002M on 100 episodes.
name: wheel-tune-scale01
experiment: cpu
tasks: [vmas/wheel]
algorithms: [mappo]
variants: [{coalition: none, name: "{algorithm}-scale01"}]
seeds: [100]
overrides: [experiment.max_n_frames=1002000, algorithm.scale_mapping=biased_softplus_1.0_0.1]
checkpoint_interval: 6000
keep_checkpoints: [480000, 960000]
evaluate_episodes: 100
resources: {num_cpus: 1, num_gpus: 0}
