"""Error metrics of a run, computed from its per-sample errors.

For each task (``primary`` = e_R, ``secondary`` = e_k) and each part
(translation: the first three components [m]; rotation: the last three [rad]),
with ``n_k`` the Euclidean norm of that part at sample k and ``dt`` the step:

- ``final_*``: n at the last sample;
- ``iae_*``: sum_k n_k * dt (integral of the absolute error) [m s, rad s];
- ``max_*``: max_k n_k;
- ``rms_*``: sqrt(mean_k n_k^2).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CONVERGED_PRIMARY_M",
    "CONVERGED_SECONDARY_M",
    "converged",
    "run_metrics",
    "task_metrics",
]

CONVERGED_PRIMARY_M = 1e-3
"""A run converged if, over its last 10 % of samples, the primary translation error
stays below this [m] ..."""
CONVERGED_SECONDARY_M = 1e-2
"""... and the secondary translation error below this [m], with no divergence."""


def task_metrics(errors: NDArray[np.float64], dt: float) -> dict[str, float]:
    """Metrics of one task's (N, 6) error array (see the module docstring)."""
    out: dict[str, float] = {}
    for part, cols in (("translation", slice(0, 3)), ("rotation", slice(3, 6))):
        n = np.linalg.norm(errors[:, cols], axis=1)
        out[f"final_{part}"] = float(n[-1])
        out[f"iae_{part}"] = float(n.sum() * dt)
        out[f"max_{part}"] = float(n.max())
        out[f"rms_{part}"] = float(np.sqrt(np.mean(n * n)))
    return out


def _tail(errors: NDArray[np.float64]) -> float:
    k = max(1, errors.shape[0] // 10)
    return float(np.linalg.norm(errors[-k:, :3], axis=1).max())


def converged(eR: NDArray[np.float64], ek: NDArray[np.float64], diverged: bool) -> bool:
    """The convergence criterion of the seed study (see the constants above)."""
    if diverged or not (np.all(np.isfinite(eR)) and np.all(np.isfinite(ek))):
        return False
    return _tail(eR) < CONVERGED_PRIMARY_M and _tail(ek) < CONVERGED_SECONDARY_M


def run_metrics(
    eR: NDArray[np.float64],
    ek: NDArray[np.float64],
    dt: float,
    diverged: bool = False,
    position_limited: NDArray[np.bool_] | None = None,
    velocity_scaled: NDArray[np.bool_] | None = None,
    qdot: NDArray[np.float64] | None = None,
) -> dict[str, Any]:
    """``primary``/``secondary`` metrics plus ``converged``, limit counts and notes."""
    out: dict[str, Any] = {
        "primary": task_metrics(eR, dt),
        "secondary": task_metrics(ek, dt),
        "samples": int(eR.shape[0]),
        "diverged": bool(diverged),
        "converged": converged(eR, ek, diverged),
    }
    notes: list[str] = []
    if diverged:
        notes.append("the run stopped early: the joint velocity became non-finite")
    tail_R, tail_k = _tail(eR), _tail(ek)
    if tail_R >= CONVERGED_PRIMARY_M:
        notes.append(f"primary target not reached: error over the last 10% of the run up to "
                     f"{tail_R:.3g} m (criterion {CONVERGED_PRIMARY_M} m)")
    if tail_k >= CONVERGED_SECONDARY_M:
        notes.append(f"secondary target not reached: error over the last 10% of the run up to "
                     f"{tail_k:.3g} m (criterion {CONVERGED_SECONDARY_M} m)")
    if position_limited is not None:
        count = int(position_limited.sum())
        out["position_limited_samples"] = count
        if count:
            notes.append(f"joint position limits were active in {count} samples")
    if velocity_scaled is not None:
        count = int(velocity_scaled.sum())
        out["velocity_scaled_samples"] = count
        if count:
            notes.append(f"joint velocities were scaled to their limits in {count} samples")
    if qdot is not None and qdot.size:
        out["max_joint_speed"] = float(np.abs(qdot).max())
    out["notes"] = notes
    return out
