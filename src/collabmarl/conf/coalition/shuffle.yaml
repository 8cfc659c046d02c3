# SHUFFLE-X: the control of SE-X. At each update it computes the coalitions exactly as se does,
# then deals the agents at random (seeded from the run's seed and the iteration) into
# coalitions of the same sizes: labels that change as often, with the same sizes, and carry no
# meaning (docs/paper-notes.md §14).
defaults:
  - se
  - _self_
layout: shuffle
