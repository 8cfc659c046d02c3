"""Coalition labeling: layouts, the ``coalition`` config, the TorchRL transform, and the
relabeling rule of the dynamic layouts (``se``, ``shuffle``) and the label history their runs
write (``coalitions.jsonl``)."""

from collabmarl.labeling.config import CoalitionConfig, DynamicConfig
from collabmarl.labeling.dynamic import CoalitionUpdate, coalition_update, window_graph
from collabmarl.labeling.history import group_history, labels_in_force, read_history
from collabmarl.labeling.spec import parse_labels, parse_layout, resolve_labels
from collabmarl.labeling.transform import CoalitionLabel, coalition_means, encode_labels

__all__ = [
    "CoalitionConfig",
    "CoalitionLabel",
    "CoalitionUpdate",
    "DynamicConfig",
    "coalition_means",
    "coalition_update",
    "encode_labels",
    "group_history",
    "labels_in_force",
    "parse_labels",
    "parse_layout",
    "read_history",
    "resolve_labels",
    "window_graph",
]
