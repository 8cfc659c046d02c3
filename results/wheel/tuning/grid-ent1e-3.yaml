# Issue 35, section 2: a MAPPO preset for wheel, tuned with the label off on seeds that no study
# uses. Candidate "ent1e-3": an entropy bonus, entropy_coef 1e-3 (BenchMARL's default is 0).
# Everything else is the cpu preset; 1M frames, scored at 480k, 960k and 1.002M on 100 episodes.
name: wheel-tune-ent1e-3
experiment: cpu
tasks: [vmas/wheel]
algorithms: [mappo]
variants: [{coalition: none, name: "{algorithm}-ent1e-3"}]
seeds: [100]
overrides: [experiment.max_n_frames=1002000, algorithm.entropy_coef=0.001]
checkpoint_interval: 6000
keep_checkpoints: [480000, 960000]
evaluate_episodes: 100
resources: {num_cpus: 1, num_gpus: 0}
