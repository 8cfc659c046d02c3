# ID-X: the one-hot agent ID, the default of EPyMARL, Mava and JaxMARL (ERRATA item 9).
defaults:
  - c
  - _self_
layout: individual
encoding: onehot
