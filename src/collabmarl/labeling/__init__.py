"""Coalition labeling: layouts, the ``coalition`` config, and the TorchRL transform."""

from collabmarl.labeling.config import CoalitionConfig
from collabmarl.labeling.spec import parse_labels, parse_layout, resolve_labels
from collabmarl.labeling.transform import CoalitionLabel, coalition_means, encode_labels

__all__ = [
    "CoalitionConfig",
    "CoalitionLabel",
    "coalition_means",
    "encode_labels",
    "parse_labels",
    "parse_layout",
    "resolve_labels",
]
