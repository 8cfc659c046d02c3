"""Structural-entropy toolkit (paper section 3.3): interaction graphs, exact and greedy optimal
encoding trees, and communities over time. Maths only: it imports no simulator, no plotting and
no CLI (rollouts live in :mod:`collabmarl.rollout`, the ``collab entropy`` command and its
figure in :mod:`collabmarl.analysis`).

Modules, bottom up: ``validation`` (input checks), ``tree`` (H^T of a given tree), ``kernels``
(numba kernels of the exact solvers), ``exact`` (subset DPs), ``counting`` (a(n), enumeration),
``brute`` (brute-force twins), ``partition_kernels`` and ``partition`` (greedy partitions:
merges and local search), ``hierarchy`` (greedy trees of height k), ``greedy`` (large swarms),
``graph_config`` and ``graphs`` (eq. 3.5/3.6), ``communities`` (H^2 partition, NMI/ARI),
``trajectory`` (the data, and its files), ``timeline``. The package's names are imported on
first use (:mod:`collabmarl.lazy`).

References: Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904
"""

from typing import TYPE_CHECKING

from collabmarl.lazy import lazy_exports

__all__ = [
    "EXACT_MAX_AGENTS",
    "EncodingTree",
    "GraphConfig",
    "Trajectory",
    "brute_force_minimum",
    "canonical_tree",
    "communities",
    "community_ari",
    "community_nmi",
    "count_encoding_trees",
    "encoding_trees_asymptotic",
    "entropy_timeline",
    "enumerate_trees",
    "exhaustive_minimum",
    "greedy_tree",
    "interaction_graph",
    "load_trajectory",
    "minimum_entropy",
    "one_dim_entropy",
    "optimal_tree",
    "proximity_graph",
    "save_trajectory",
    "timeline_json",
    "tree_entropy",
    "tree_height",
]
lazy_exports(
    __name__,
    __all__,
    {
        "brute": ("brute_force_minimum", "exhaustive_minimum"),
        "communities": ("communities", "community_ari", "community_nmi"),
        "counting": ("count_encoding_trees", "encoding_trees_asymptotic", "enumerate_trees"),
        "exact": ("EXACT_MAX_AGENTS", "minimum_entropy", "optimal_tree"),
        "graph_config": ("GraphConfig",),
        "graphs": ("interaction_graph", "proximity_graph"),
        "greedy": ("greedy_tree",),
        "timeline": ("entropy_timeline", "timeline_json"),
        "trajectory": ("Trajectory", "load_trajectory", "save_trajectory"),
        "tree": ("EncodingTree", "canonical_tree", "one_dim_entropy", "tree_entropy"),
        "validation": ("tree_height",),
    },
)

if TYPE_CHECKING:
    from collabmarl.entropy.brute import brute_force_minimum, exhaustive_minimum
    from collabmarl.entropy.communities import communities, community_ari, community_nmi
    from collabmarl.entropy.counting import (
        count_encoding_trees,
        encoding_trees_asymptotic,
        enumerate_trees,
    )
    from collabmarl.entropy.exact import EXACT_MAX_AGENTS, minimum_entropy, optimal_tree
    from collabmarl.entropy.graph_config import GraphConfig
    from collabmarl.entropy.graphs import interaction_graph, proximity_graph
    from collabmarl.entropy.greedy import greedy_tree
    from collabmarl.entropy.timeline import entropy_timeline, timeline_json
    from collabmarl.entropy.trajectory import Trajectory, load_trajectory, save_trajectory
    from collabmarl.entropy.tree import EncodingTree, canonical_tree, one_dim_entropy, tree_entropy
    from collabmarl.entropy.validation import tree_height
