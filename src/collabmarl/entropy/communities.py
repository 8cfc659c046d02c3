"""Communities of agents (the children of the root of the optimal height-2 tree) and how well
they agree with given coalition labels.

The unrestricted optimum is a full binary hierarchy, not a coalition structure, so communities
come from H^2 (``docs/paper-notes.md`` §3). Agreement uses scikit-learn's reference
implementations of normalised mutual information and the adjusted Rand index.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from collabmarl.entropy.exact import EXACT_MAX_AGENTS, optimal_tree
from collabmarl.entropy.greedy import greedy_tree
from collabmarl.entropy.validation import check_weights
from collabmarl.errors import CollabError

__all__ = ["communities", "community_nmi", "community_ari"]

Method = Literal["exact", "greedy", "auto"]


def communities(
    weights: Any, *, method: Method = "exact", allow_self_loops: bool = False
) -> np.ndarray:
    r"""Community label per agent: the children of the root of the optimal height-2 tree.

    .. math:: \mathcal{P}^* = \arg\min_{\mathcal{P}} H^{\mathcal{P}}(G), \qquad
              H^2(G) = H^{\mathcal{P}^*}(G)

    Labels are 0, 1, ... in order of each community's smallest agent. Isolated agents are
    communities of their own.

    Parameters
    ----------
    weights : array_like or scipy.sparse matrix, shape [n, n]
    method : {"exact", "greedy", "auto"}, default "exact"
        ``auto`` is exact while every connected component is within the exact range, greedy
        otherwise.

    References
    ----------
    Li & Pan (2016), IEEE Trans. Inf. Theory 62(6). doi:10.1109/TIT.2016.2555904

    Examples
    --------
    >>> W = np.zeros((5, 5))
    >>> for i, j in [(0, 1), (1, 2), (0, 2), (3, 4)]:
    ...     W[i, j] = W[j, i] = 1.0
    >>> communities(W).tolist()
    [0, 0, 0, 1, 1]
    """
    if method not in ("exact", "greedy", "auto"):
        raise CollabError(f"method={method!r} is unknown; use 'exact', 'greedy' or 'auto'")
    w = check_weights(weights, allow_self_loops=allow_self_loops)
    if method == "auto":
        method = "exact" if _exact_feasible(w) else "greedy"
    if method == "exact":
        return optimal_tree(w, height=2).communities()
    return greedy_tree(w, height=2).communities()


def _exact_feasible(w: Any) -> bool:
    from scipy.sparse.csgraph import connected_components

    _, comp = connected_components(w, directed=False)
    return int(np.bincount(comp).max()) <= EXACT_MAX_AGENTS[2]


def community_nmi(labels: Any, truth: Any) -> float:
    """Normalised mutual information between communities and given coalition labels, in [0, 1].

    scikit-learn's ``normalized_mutual_info_score`` (arithmetic normalisation).

    >>> community_nmi([0, 0, 1, 1], [1, 1, 0, 0])
    1.0
    """
    a, b = _pair(labels, truth)
    from sklearn.metrics import normalized_mutual_info_score  # slow to import: on first use

    return float(normalized_mutual_info_score(b, a))


def community_ari(labels: Any, truth: Any) -> float:
    """Adjusted Rand index between communities and given coalition labels (1: identical).

    >>> community_ari([0, 0, 1, 1], [0, 0, 1, 1])
    1.0
    """
    a, b = _pair(labels, truth)
    from sklearn.metrics import adjusted_rand_score  # slow to import: on first use

    return float(adjusted_rand_score(b, a))


def _pair(labels: Any, truth: Any) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(labels).ravel()
    b = np.asarray(truth).ravel()
    if a.shape != b.shape:
        raise CollabError(
            f"labels has {a.size} entries but truth has {b.size}; give one coalition label per "
            "agent"
        )
    return a, b
