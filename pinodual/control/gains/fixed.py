"""Fixed proportional gain: the classic controller's K1, K2 of eq. (4)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinodual.exceptions import GainError

__all__ = ["FixedGain"]


class FixedGain:
    """``u = K e`` with a constant gain K [1/s].

    Args:
        K: A scalar (same gain on every component), a vector (diagonal gain,
            one entry per error component) or a square matrix. Every entry must
            be finite; scalar and diagonal gains must be non-negative.

    Raises:
        GainError: K is not finite, negative, or not 0-, 1- or 2-dimensional.

    """

    def __init__(self, K: ArrayLike) -> None:
        arr = np.array(K, dtype=float)
        if arr.ndim > 2 or (arr.ndim == 2 and arr.shape[0] != arr.shape[1]):
            raise GainError(
                f"K must be a scalar, a vector or a square matrix, got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise GainError("K must be finite")
        if arr.ndim < 2 and np.any(arr < 0):
            raise GainError(f"K must be non-negative, got {arr.tolist()}")
        self.K = arr
        self.K.setflags(write=False)
        self._matrix = arr.ndim == 2

    def __call__(self, error: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
        """Return ``K e``; ``dt`` [s] is not used."""
        if self._matrix:
            return self.K @ error
        return self.K * error

    def reset(self) -> None:
        """Nothing to reset: a fixed gain has no state."""

    def __repr__(self) -> str:
        return f"FixedGain({self.K.tolist()!r})"
