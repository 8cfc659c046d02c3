"""The interaction graph's settings (paper eq. 3.5 and 3.6): :class:`GraphConfig`, a
dataclass that the ``coalition.dynamic.graph`` config mirrors. Numpy only, so that reading a
config imports none of the graph kernels (:mod:`collabmarl.entropy.graphs`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from collabmarl.errors import CollabError

__all__ = ["GraphConfig", "Kernel"]

Kernel = Literal["gaussian", "inverse"]


@dataclass(frozen=True)
class GraphConfig:
    """How to turn agents' dynamics into weights. The paper gives no values; these defaults keep
    each factor on a similar scale for VMAS units (positions ~1, velocities ~1, accelerations ~10).
    """

    kernel: Kernel = "gaussian"
    """``gaussian`` (eq. 3.5) or ``inverse`` (eq. 3.6)."""
    alpha: float = 1.0
    """Overall scale in the exponent of eq. 3.5 (unused by ``inverse``)."""
    beta: float = 1.0
    """Weight of the velocity difference."""
    gamma: float = 0.01
    """Weight of the acceleration difference."""
    eps: float = 1e-3
    """Added to the denominator of eq. 3.6; must be > 0."""
    tau: float = 0.0
    """Edge threshold: keep W > tau (strict)."""
    window: int = 1
    """Aggregate the graphs of the last ``window`` frames (1: no aggregation)."""
    reduce: Literal["mean", "sum"] = "mean"
    """How the window aggregates: ``mean`` (over the frames available) or ``sum``."""

    def __post_init__(self) -> None:
        if self.kernel not in ("gaussian", "inverse"):
            raise CollabError(f"kernel={self.kernel!r} is unknown; use 'gaussian' or 'inverse'")
        for name in ("alpha", "beta", "gamma", "eps", "tau"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise CollabError(f"{name}={value!r} must be a real number")
            if not np.isfinite(value) or value < 0:
                raise CollabError(f"{name}={value} must be finite and >= 0")
        if self.kernel == "inverse" and self.eps <= 0:
            raise CollabError(
                f"eps={self.eps} must be > 0 for the inverse kernel, or coincident agents get "
                "infinite weight"
            )
        if isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 1:
            raise CollabError(f"window={self.window!r} must be an int >= 1 (1: no window)")
        if self.reduce not in ("mean", "sum"):
            raise CollabError(f"reduce={self.reduce!r} is unknown; use 'mean' or 'sum'")

    @property
    def needs_velocity(self) -> bool:
        return self.beta > 0

    @property
    def needs_acceleration(self) -> bool:
        return self.gamma > 0
