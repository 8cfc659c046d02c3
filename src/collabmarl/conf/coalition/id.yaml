# ID-X: the one-hot agent ID, the default of EPyMARL, Mava and JaxMARL (docs/paper-notes.md §9).
defaults:
  - c
  - _self_
layout: individual
encoding: onehot
