# collab train: BenchMARL's own config tree, plus the `coalition` group and a thread setting.
defaults:
  - experiment: base_experiment
  - algorithm: ???
  - task: ???
  - model: layers/mlp
  - model@critic_model: layers/mlp
  - coalition: c
  - _self_

seed: 0
# Torch intra-op threads for this run. 1 is right when runs share the machine's cores.
threads: 1

hydra:
  searchpath:
    - pkg://benchmarl/conf
