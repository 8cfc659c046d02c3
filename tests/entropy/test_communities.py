"""Communities are the root's children of the optimal H^2 tree; NMI/ARI are scikit-learn's."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score

from collabmarl.entropy import communities, community_ari, community_nmi, optimal_tree
from collabmarl.errors import CollabError


@pytest.mark.parametrize("seed", range(10))
def test_communities_are_the_height_two_partition(seed: int, make_graph) -> None:  # type: ignore[no-untyped-def]
    w = make_graph(np.random.default_rng(seed), 7, "sparse" if seed % 2 else "dense")
    labels = communities(w)
    tree = optimal_tree(w, height=2).as_tuple()
    groups = [sorted(_leaves(child)) for child in tree]  # the root's children
    assert sorted(a for g in groups for a in g) == list(range(7))
    for group in groups:  # each child is one community, and no two share a label
        assert len({int(labels[a]) for a in group}) == 1
    assert len({int(labels[g[0]]) for g in groups}) == len(groups)
    assert labels[0] == 0 and set(np.unique(labels)) == set(range(len(tree)))
    assert len(communities(w, method="greedy")) == 7


def test_agreement_scores_are_sklearn() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, 3, 12), rng.integers(0, 2, 12)
    assert community_nmi(a, b) == normalized_mutual_info_score(b, a)
    assert community_ari(a, b) == adjusted_rand_score(b, a)
    assert community_nmi([0, 0, 1], [5, 5, 7]) == 1.0


def test_agreement_errors() -> None:
    with pytest.raises(CollabError, match="labels has 2 entries but truth has 3"):
        community_ari([0, 1], [0, 1, 1])
    with pytest.raises(CollabError, match="method='louvain' is unknown"):
        communities(np.zeros((2, 2)), method="louvain")  # type: ignore[arg-type]


def _leaves(node) -> list[int]:  # type: ignore[no-untyped-def]
    return [node] if isinstance(node, int) else [a for child in node for a in _leaves(child)]
