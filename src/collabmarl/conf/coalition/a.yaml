# A-X: the coalition's mean observation only, no label (Table 2, Aggr. without Lbl.).
defaults:
  - c
  - _self_
label: false
aggregate: true
