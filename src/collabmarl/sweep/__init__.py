"""Sweeps: a grid of experiment configs, run by an executor (Ray tasks or in-process), resumable.

``grid`` turns a YAML grid into runs with stable ids; ``worker`` runs one run (resuming from its
checkpoint); ``executors`` and ``ray_executor`` decide where runs run; ``runner`` drives a
sitting of a sweep and ``status`` records it; ``cli`` is ``collab benchmark``.
"""

from collabmarl.sweep.grid import GridSpec, RunSpec, Variant, expand, load_grid, named_grids
from collabmarl.sweep.status import RunStatus, SweepStatus, format_table

__all__ = [
    "GridSpec",
    "RunSpec",
    "Variant",
    "expand",
    "load_grid",
    "named_grids",
    "RunStatus",
    "SweepStatus",
    "format_table",
]
