# SE-X: labels from the structural-entropy (H^2) communities of the current policy's rollouts,
# updated during training (docs/paper-notes.md §14). Each update rolls out the policy, builds the
# interaction graph, takes its communities, merges them down to max_coalitions and keeps each
# coalition's label where it overlaps most with the previous labels.
defaults:
  - c
  - _self_
layout: se
dynamic:
  # Labels until the first update: any static layout within max_coalitions labels.
  start: single
  # Relabel after every `interval` training iterations.
  interval: 5
  # The measuring rollout: parallel episodes, steps each (null: the task's max_steps), and
  # whether the policy acts deterministically (its mode) or samples as in collection.
  episodes: 4
  steps: null
  deterministic: true
  # K: the most coalitions; labels lie in 0..K-1 and the one-hot width is K for the whole run.
  max_coalitions: 4
  # The interaction graph (eq. 3.5/3.6, collabmarl.entropy.GraphConfig), aggregated over the last
  # `window` frames of each episode and averaged over the episodes. alpha and tau were tuned on
  # label-off policies (docs/paper-notes.md §14, results/dynamic/tune_graph.py).
  graph:
    kernel: gaussian
    alpha: 100.0
    beta: 1.0
    gamma: 0.01
    eps: 0.001
    tau: 0.5
    window: 25
    reduce: mean
