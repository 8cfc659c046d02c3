# The paper's setting: BenchMARL's defaults, 3M frames (2 to 7 hours a run on a 2-core CPU).
defaults:
  - base_experiment
  - _self_

max_n_frames: 3_000_000
loggers: [csv]
checkpoint_interval: 120_000
checkpoint_at_end: true
