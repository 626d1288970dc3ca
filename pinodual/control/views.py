"""Compiled views of arrays without reference counting, for the control step's kernels.

A view of a numba array costs a reference count and a meminfo check per view; inside
the compiled step, which makes hundreds of views of its workspace, these bare views
(``numba.carray`` over the array's data) cost nothing. Only for use while the array
itself is alive (inside the call that received it), and only where the caller has
checked that the entries it reads lie inside it.
"""

from __future__ import annotations

import numpy as np
from numba import carray, njit

from pinodual.kinematics.kernels import as_f64_pointer

__all__ = ["bare1", "bare2", "bare3"]

_jit = njit(cache=True, nogil=True, fastmath=False, error_model="numpy")


@_jit
def bare1(w: np.ndarray) -> np.ndarray:
    """The C-contiguous 1-D ``w`` as an array without reference counting (its views are free).

    Only for use while ``w`` itself is alive (inside the call that received it).
    """
    return carray(as_f64_pointer(w.ctypes.data), (w.shape[0],))


@_jit
def bare2(w: np.ndarray) -> np.ndarray:
    """:func:`bare1` for a C-contiguous 2-D array."""
    return carray(as_f64_pointer(w.ctypes.data), (w.shape[0], w.shape[1]))


@_jit
def bare3(w: np.ndarray) -> np.ndarray:
    """:func:`bare1` for a C-contiguous 3-D array."""
    return carray(as_f64_pointer(w.ctypes.data), (w.shape[0], w.shape[1], w.shape[2]))
