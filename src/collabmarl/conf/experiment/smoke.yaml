# Seconds a run: for tests and for checking that a config builds. It learns nothing.
defaults:
  - base_experiment
  - _self_

max_n_iters: 1
max_n_frames: null
on_policy_collected_frames_per_batch: 200
on_policy_n_envs_per_worker: 2
on_policy_n_minibatch_iters: 1
on_policy_minibatch_size: 100
off_policy_collected_frames_per_batch: 200
off_policy_n_envs_per_worker: 2
off_policy_n_optimizer_steps: 2
off_policy_train_batch_size: 64
off_policy_memory_size: 10_000
evaluation_interval: 200
evaluation_episodes: 2
render: false
loggers: [csv]
checkpoint_interval: 0
checkpoint_at_end: true
