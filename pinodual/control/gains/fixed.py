"""Fixed proportional gain: the classic controller's K1, K2 of eq. (4)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinodual.control.gains.kernels import gain_into
from pinodual.control.gains.provider import GainProvider, KernelGain
from pinodual.exceptions import GainError

__all__ = ["FixedGain"]


class FixedGain(GainProvider):
    """``u = K e`` with a constant gain K [1/s].

    Args:
        K: A scalar (same gain on every component), a vector (diagonal gain,
            one entry per error component) or a square matrix. Every entry must
            be finite; scalar and diagonal gains must be non-negative.

    Attributes:
        dim: The error dimension a vector or matrix K fixes, ``None`` for a scalar.

    Raises:
        GainError: K is not numbers, not finite, negative, or not 0-, 1- or
            2-dimensional.

    """

    def __init__(self, K: ArrayLike) -> None:
        if isinstance(K, (str, bytes, bool, np.bool_)):
            raise GainError(f"K must be numbers, got {K!r}")
        try:
            arr = np.array(K, dtype=float)
        except OverflowError:
            raise GainError("K must be finite (an integer is too large for a float)") from None
        except (TypeError, ValueError):
            raise GainError(f"K must be numbers, got {K!r:.60}") from None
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
        self.dim = None if arr.ndim == 0 else int(arr.shape[0])
        self._Kvec: NDArray[np.float64] | None = None

    def __call__(self, error: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
        """Return ``K e``; ``dt`` [s] is not used."""
        if self._matrix:
            return self.K @ error
        return self.K * error

    def command_into(
        self, error: NDArray[np.float64], dt: float, feedforward: NDArray[np.float64],
        out: NDArray[np.float64], u: NDArray[np.float64],
    ) -> None:
        """``u = K e`` and ``out = feedforward + u`` in one compiled call (same arithmetic)."""
        if self._matrix:
            super().command_into(error, dt, feedforward, out, u)
            return
        K = self._Kvec
        if K is None or K.shape != error.shape:
            K = self._Kvec = np.broadcast_to(self.K, error.shape).astype(float)
        if not gain_into(K, error, feedforward, u, out):
            raise GainError(f"FixedGain: error, feed-forward, output and command must have "
                            f"one shape, got {error.shape}, {feedforward.shape}, {out.shape}, "
                            f"{u.shape}")

    def kernel_gain(self, dim: int) -> KernelGain | None:
        """``("fixed", (K,))``, one gain per row.

        ``None`` for a matrix K or a subclass that overrides :meth:`command_into`.
        """
        if self._matrix or type(self).command_into is not FixedGain.command_into:
            return None
        if self.dim is not None and self.dim != dim:
            raise GainError(f"FixedGain of dimension {self.dim} on a task of {dim} rows")
        K = np.broadcast_to(self.K, (dim,)).astype(float)
        K.setflags(write=False)
        return KernelGain("fixed", (K,))

    def __repr__(self) -> str:
        return f"FixedGain({self.K.tolist()!r})"
