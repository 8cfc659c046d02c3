# CA-X: label and coalition-mean observation (Table 2, Lbl. + Aggr.).
defaults:
  - c
  - _self_
aggregate: true
