"""COLLAB for PettingZoo envs, whichever trainer steps them: the coalition-label wrapper
(:func:`coalition_labels_v0`, :mod:`collabmarl.labeling.pettingzoo`) and the cooperation monitor
(:class:`CooperationMonitor`, :mod:`collabmarl.labeling.monitor`). Needs the ``pettingzoo``
extra; the trainers' adapters are :mod:`collabmarl.trainers`.
"""

from collabmarl.labeling.monitor import CooperationMonitor, EpisodeReading
from collabmarl.labeling.pettingzoo import (
    AECCoalitionLabels,
    CoalitionLabelsParallel,
    agent_groups,
    coalition_labels_v0,
)

__all__ = [
    "AECCoalitionLabels",
    "CoalitionLabelsParallel",
    "CooperationMonitor",
    "EpisodeReading",
    "agent_groups",
    "coalition_labels_v0",
]
