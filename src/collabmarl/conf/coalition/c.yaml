# C-X: the coalition label appended to each observation (the paper's COLLAB, eq. 3.1).
# layout: a list such as [0,0,1,1], contiguous:K, roundrobin:K, single, individual, none,
#         auto for the task's default (conf/task_coalitions.yaml), or one layout per agent
#         group, e.g. '{agent: "contiguous:2", adversary: single}'.
layout: auto
# scalar: the raw integer label, as in the paper; onehot: one column per coalition.
encoding: scalar
# Append the label (the paper's "Lbl.").
label: true
# Append the mean observation of the agent's coalition (the paper's "Aggr.").
aggregate: false
# Algorithm name in every output; null derives it from the variant, e.g. c-mappo.
name: null
# Settings of a dynamic layout (se, shuffle: conf/coalition/se.yaml); null for static layouts.
dynamic: null
