# Learns in minutes on 2 CPU cores, one thread a run (tuned on balance, see docs/training.md).
defaults:
  - base_experiment
  - _self_

max_n_frames: 180_000
lr: 0.0003
on_policy_collected_frames_per_batch: 6000
on_policy_n_envs_per_worker: 60
on_policy_n_minibatch_iters: 10
on_policy_minibatch_size: 400
off_policy_collected_frames_per_batch: 6000
off_policy_n_envs_per_worker: 60
off_policy_n_optimizer_steps: 100
off_policy_train_batch_size: 256
off_policy_memory_size: 300_000
evaluation_interval: 30_000
evaluation_episodes: 10
render: false
loggers: [csv]
checkpoint_interval: 30_000
checkpoint_at_end: true
