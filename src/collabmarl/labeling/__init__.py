"""Coalition labeling: layouts, the ``coalition`` config, the TorchRL transform, and the
relabeling rule of the dynamic layouts (``se``, ``shuffle``), the label history their runs
write (``coalitions.jsonl``), and the cooperation monitor any trainer can feed. The PettingZoo
wrapper (``labeling/pettingzoo.py``) needs the pettingzoo extra, so it is imported from
:mod:`collabmarl.pettingzoo`, not from here."""

from typing import TYPE_CHECKING

from collabmarl.lazy import lazy_exports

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
lazy_exports(
    __name__,
    __all__,
    {
        "config": ("CoalitionConfig", "DynamicConfig"),
        "dynamic": ("CoalitionUpdate", "coalition_update", "window_graph"),
        "history": ("group_history", "labels_in_force", "read_history"),
        "monitor": ("CooperationMonitor", "EpisodeReading"),
        "spec": ("parse_labels", "parse_layout", "resolve_labels"),
        "transform": ("CoalitionLabel", "coalition_means", "encode_labels"),
    },
)

if TYPE_CHECKING:
    from collabmarl.labeling.config import CoalitionConfig, DynamicConfig
    from collabmarl.labeling.dynamic import CoalitionUpdate, coalition_update, window_graph
    from collabmarl.labeling.history import group_history, labels_in_force, read_history
    from collabmarl.labeling.monitor import CooperationMonitor, EpisodeReading
    from collabmarl.labeling.spec import parse_labels, parse_layout, resolve_labels
    from collabmarl.labeling.transform import CoalitionLabel, coalition_means, encode_labels
