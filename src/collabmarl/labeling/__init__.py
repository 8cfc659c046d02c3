"""Coalition labeling: layouts, the ``coalition`` config, the TorchRL transform, and the
relabeling rule of the dynamic layouts (``se``, ``shuffle``), the label history their runs
write (``coalitions.jsonl``), and the cooperation monitor any trainer can feed. The PettingZoo
wrapper (``labeling/pettingzoo.py``) needs the pettingzoo extra, so it is imported from
:mod:`collabmarl.pettingzoo`, not from here."""

from collabmarl.labeling.config import CoalitionConfig, DynamicConfig
from collabmarl.labeling.dynamic import CoalitionUpdate, coalition_update, window_graph
from collabmarl.labeling.history import group_history, labels_in_force, read_history
from collabmarl.labeling.monitor import CooperationMonitor, EpisodeReading
from collabmarl.labeling.spec import parse_labels, parse_layout, resolve_labels
from collabmarl.labeling.transform import CoalitionLabel, coalition_means, encode_labels

__all__ = [
    "CoalitionConfig",
    "CoalitionLabel",
    "CoalitionUpdate",
    "CooperationMonitor",
    "DynamicConfig",
    "EpisodeReading",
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
