# X: plain BenchMARL, observations untouched.
defaults:
  - c
  - _self_
layout: none
