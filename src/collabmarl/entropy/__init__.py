"""Structural-entropy toolkit: interaction graphs, exact and greedy optimal encoding trees."""

from collabmarl.entropy.exact import EXACT_MAX_AGENTS, minimum_entropy, optimal_tree
from collabmarl.entropy.tree import EncodingTree, canonical_tree, one_dim_entropy, tree_entropy

__all__ = [
    "EXACT_MAX_AGENTS",
    "EncodingTree",
    "canonical_tree",
    "minimum_entropy",
    "one_dim_entropy",
    "optimal_tree",
    "tree_entropy",
]
