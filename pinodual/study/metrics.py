"""Error metrics of a run, computed from its per-sample errors.

For each task (``primary`` = e_R, ``secondary`` = e_k) and each part
(translation: the first three components [m]; rotation: the last three [rad]),
with ``n_k`` the Euclidean norm of that part at sample k and ``dt`` the step:

- ``final_*``: n at the last sample;
- ``iae_*``: sum_k n_k * dt (integral of the absolute error) [m s, rad s];
- ``max_*``: max_k n_k;
- ``rms_*``: sqrt(mean_k n_k^2).

A run that diverged may have no sample at all (it stopped at step 0) or
non-finite errors: a metric that cannot be computed from finite samples is
``None`` (``null`` in JSON), ``converged`` is false, and with no samples the
run counts as diverged.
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


def _finite(value: float) -> float | None:
    return value if np.isfinite(value) else None


def _as_errors(errors: NDArray[np.float64]) -> NDArray[np.float64]:
    """``errors`` as an (N, 6) float array; N may be 0."""
    arr = np.asarray(errors, dtype=float)
    return arr.reshape(0, 6) if arr.size == 0 else arr


def task_metrics(errors: NDArray[np.float64], dt: float) -> dict[str, float | None]:
    """Metrics of one task's (N, 6) error array (see the module docstring).

    Every value is ``None`` when there is no sample, or when the norms are
    not all finite (``final_*`` only needs the last sample to be finite).
    """
    e = _as_errors(errors)
    out: dict[str, float | None] = {}
    for part, cols in (("translation", slice(0, 3)), ("rotation", slice(3, 6))):
        with np.errstate(over="ignore", invalid="ignore"):
            n = np.linalg.norm(e[:, cols], axis=1)
        if n.size == 0:
            out.update({f"{m}_{part}": None for m in ("final", "iae", "max", "rms")})
            continue
        with np.errstate(over="ignore", invalid="ignore"):
            out[f"final_{part}"] = _finite(float(n[-1]))
            out[f"iae_{part}"] = _finite(float(n.sum() * dt))
            out[f"max_{part}"] = _finite(float(n.max()))
            out[f"rms_{part}"] = _finite(float(np.sqrt(np.mean(n * n))))
    return out


def _tail(errors: NDArray[np.float64]) -> float | None:
    """Largest translation error over the last 10 % of samples [m]; None if unknown."""
    e = _as_errors(errors)
    if e.shape[0] == 0:
        return None
    k = max(1, e.shape[0] // 10)
    with np.errstate(over="ignore", invalid="ignore"):
        return _finite(float(np.linalg.norm(e[-k:, :3], axis=1).max()))


def converged(eR: NDArray[np.float64], ek: NDArray[np.float64], diverged: bool) -> bool:
    """The convergence criterion of the seed study (see the constants above).

    False for a diverged run, one without samples, or non-finite errors.
    """
    if diverged or not (np.all(np.isfinite(eR)) and np.all(np.isfinite(ek))):
        return False
    tail_R, tail_k = _tail(eR), _tail(ek)
    if tail_R is None or tail_k is None:
        return False
    return tail_R < CONVERGED_PRIMARY_M and tail_k < CONVERGED_SECONDARY_M


def run_metrics(
    eR: NDArray[np.float64],
    ek: NDArray[np.float64],
    dt: float,
    diverged: bool = False,
    position_limited: NDArray[np.bool_] | None = None,
    velocity_scaled: NDArray[np.bool_] | None = None,
    qdot: NDArray[np.float64] | None = None,
) -> dict[str, Any]:
    """``primary``/``secondary`` metrics plus ``converged``, limit counts and notes.

    Never raises on a short run: with no sample (a run that diverged at step
    0) the task metrics are ``None``, ``samples`` is 0 and ``diverged`` true.
    """
    samples = int(_as_errors(eR).shape[0])
    diverged = bool(diverged) or samples == 0
    out: dict[str, Any] = {
        "primary": task_metrics(eR, dt),
        "secondary": task_metrics(ek, dt),
        "samples": samples,
        "diverged": diverged,
        "converged": converged(eR, ek, diverged),
    }
    notes: list[str] = []
    if samples == 0:
        notes.append("the run has no samples: the joint velocity was non-finite at step 0")
    elif diverged:
        notes.append("the run stopped early: the joint velocity became non-finite")
    tail_R, tail_k = _tail(eR), _tail(ek)
    if tail_R is not None and tail_R >= CONVERGED_PRIMARY_M:
        notes.append(f"primary target not reached: error over the last 10% of the run up to "
                     f"{tail_R:.3g} m (criterion {CONVERGED_PRIMARY_M} m)")
    if tail_k is not None and tail_k >= CONVERGED_SECONDARY_M:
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
        out["max_joint_speed"] = _finite(float(np.abs(qdot).max()))
    out["notes"] = notes
    return out
