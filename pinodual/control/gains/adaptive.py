"""Adaptive gain: high-gain lambda-tracking with integral action and speed-aware freezing.

The task error is split into blocks of components with one unit each (a pose
task: translation [m] then rotation [rad]). Block ``b`` has one scalar gain
``k_b`` [1/s] and the task keeps the integral ``z`` of its error [m s, rad s].
At every step, with ``e = e(t)`` and ``d_b = max(|e_b| - tolerance, 0)``::

    k_b(t) = min(k_max, STEP_GAIN / dt, k_b(t-1) + rate * d_b**2 * dt)   adaptation
    z(t)   = clip(z(t-1) + e dt, -z_max,b, z_max,b)                integral,
             z_max,b = integral_max * integral_time / k_b(t)        clamped (anti-windup)
    u_b(t) = k_b(t) * (e_b + z_b(t) / integral_time)                command

The bound ``STEP_GAIN / dt`` keeps ``k dt <= 0.75``, so the sampled loop
``e(t + dt) = (1 - k dt) e(t)`` of a first-level task stays monotone at any step
(at dt = 0.01 s it is 75 1/s, above the default ``k_max``). ``z_max,b`` keeps
the integral command ``k_b z_b / integral_time`` of every component within
``integral_max`` [m/s, rad/s]; ``integral_time = 0`` turns the integral off
(z stays 0).

The adaptation is the lambda-tracking controller of non-identifier-based
adaptive control (Ilchmann; see docs/adaptive.md): for a loop whose gain from
u to -de/dt is known to be positive, which is what a velocity-resolved task
stack gives (de/dt = xdot_d - J qdot = -M u with M positive semi-definite, see
docs/adaptive.md), the gain grows while the error is outside the tolerance
band and stops growing inside it, so no value has to be tuned to the plant.

Joint speed limits: a :class:`~pinodual.TaskStack` with
``JointVelocityLimits(arm, method="scale-levels")`` among its constraints scales
the feedback commands of each level down (highest priority first) until every
joint speed is within the limits, and reports the factor through
:meth:`command_scaled`. (Until the next release the provider also asks for this
itself by default, through the deprecated :attr:`limits_joint_speed`.) In a step
whose command was scaled, the provider takes back that step's adaptation and
integration (conditional integration): neither the gains nor the integral wind
up against the limit.

The initial gains are drawn uniformly in ``[0, gain_max)`` from
``numpy.random.default_rng(seed)`` (the random initialisation of the seed study)
unless ``gains`` gives them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinodual._deprecation import deprecated
from pinodual._validate import finite_array, finite_float, integer, shown
from pinodual.control.gains.provider import GainProvider
from pinodual.exceptions import GainError

__all__ = ["MAX_DIM", "STEP_GAIN", "AdaptiveGain"]

STEP_GAIN = 0.75
"""Largest k dt of any gain: the gains are also bounded by ``STEP_GAIN / dt`` [1/s]."""

MAX_DIM = 10_000
"""Largest error dimension of an :class:`AdaptiveGain` (checked before any array is made)."""


class AdaptiveGain(GainProvider):
    """Lambda-tracking adaptive proportional-integral gain (see the module docstring).

    Args:
        dim: Number of error components, 1 to :data:`MAX_DIM`.
        blocks: Sizes of the blocks that share a gain, in component order, summing
            to ``dim`` (a pose task: ``(3, 3)``, translation then rotation);
            ``None``: one block of ``dim``.
        gain_max: Upper bound k_max of every gain [1/s], > 0 (at each step the gains
            are also kept below :data:`STEP_GAIN` / dt).
        rate: Adaptation rate [1/(unit^2 s^2)] (unit: the block's, m or rad), >= 0.
        tolerance: Half-width of the band in which the gains stop growing
            [m or rad], >= 0.
        integral_time: Integral time T_I [s], >= 0 (0: no integral action).
        integral_max: Bound of each component's integral command [m/s, rad/s], >= 0.
        gains: Initial gains, one per block [1/s], in [0, gain_max]; ``None``
            draws them (see ``seed``).
        seed: Seed of the initial gains when ``gains`` is ``None``.
        limits_joint_speed: Deprecated (giving it raises a DeprecationWarning):
            whether the provider asks the task stack to keep the joint speeds
            within the model's velocity limits. Give the stack
            ``JointVelocityLimits(arm, method="scale-levels")`` instead. Default
            (``None``): it asks, until the next release, which drops the argument
            and the asking.

    Attributes:
        dim: The error dimension.
        limits_joint_speed: Whether it asks (see the argument; deprecated).

    Raises:
        GainError: A parameter is not finite or out of range (``dim`` above
            :data:`MAX_DIM` included), ``blocks`` is not a list or tuple of
            integers summing to ``dim``, or ``gains`` has the wrong shape or range.

    """

    def __init__(
        self,
        dim: int,
        blocks: Sequence[int] | None = None,
        gain_max: float = 60.0,
        rate: float = 1e5,
        tolerance: float = 1e-4,
        integral_time: float = 0.3,
        integral_max: float = 0.2,
        gains: ArrayLike | None = None,
        seed: int | None = None,
        limits_joint_speed: bool | None = None,
    ) -> None:
        self.dim = integer(dim, "dim", lo=1, exc=GainError)
        if self.dim > MAX_DIM:
            raise GainError(f"dim must be at most {MAX_DIM} (MAX_DIM), got {self.dim}")
        if blocks is not None and not (isinstance(blocks, (list, tuple)) or (
                isinstance(blocks, np.ndarray) and blocks.ndim == 1)):
            raise GainError(f"blocks must be a list or tuple of block sizes, got {shown(blocks)}")
        if blocks is not None and len(blocks) > self.dim:
            raise GainError(f"blocks must sum to dim = {self.dim}, got {len(blocks)} blocks")
        sizes = [self.dim] if blocks is None else [
            integer(b, f"blocks[{i}]", lo=1, exc=GainError) for i, b in enumerate(blocks)]
        if sum(sizes) != self.dim:
            raise GainError(f"blocks must sum to dim = {self.dim}, got {sizes}")
        self.blocks = tuple(sizes)
        self.gain_max = finite_float(gain_max, "gain_max", lo=0.0, lo_open=True, exc=GainError)
        self.rate = finite_float(rate, "rate", lo=0.0, exc=GainError)
        self.tolerance = finite_float(tolerance, "tolerance", lo=0.0, exc=GainError)
        self.integral_time = finite_float(integral_time, "integral_time", lo=0.0, exc=GainError)
        self.integral_max = finite_float(integral_max, "integral_max", lo=0.0, exc=GainError)
        if limits_joint_speed is None:
            limits_joint_speed = True
        elif not isinstance(limits_joint_speed, (bool, np.bool_)):
            raise GainError(f"limits_joint_speed must be True or False, got "
                            f"{limits_joint_speed!r}")
        else:
            deprecated("AdaptiveGain(limits_joint_speed=...) is deprecated; keep the joint "
                       "speeds with TaskStack(..., constraints=[JointVelocityLimits(arm, "
                       "method='scale-levels')])")
        self.limits_joint_speed = bool(limits_joint_speed)
        self.seed = None if seed is None else integer(seed, "seed", lo=0, exc=GainError)
        nb = len(self.blocks)
        if gains is None:
            k0 = np.random.default_rng(self.seed).uniform(0.0, self.gain_max, size=nb)
        else:
            k0 = finite_array(gains, "gains", (nb,), exc=GainError)
            if np.any(k0 < 0) or np.any(k0 > self.gain_max):
                raise GainError(f"gains must lie in [0, gain_max = {self.gain_max:g}], "
                                f"got {k0.tolist()}")
        self._k0 = k0.copy()
        self._k = k0.copy()
        self._z = np.zeros(self.dim)
        self._k_prev = k0.copy()
        self._z_prev = np.zeros(self.dim)
        # Component -> block index, and each component's gain (updated every step).
        self._owner = np.repeat(np.arange(nb), self.blocks)
        self._shape = (self.dim,)

    @property
    def gains(self) -> NDArray[np.float64]:
        """Current gains k_b(t), one per block [1/s] (a copy)."""
        return self._k.copy()

    @property
    def integral(self) -> NDArray[np.float64]:
        """Current error integral z(t) [m s, rad s] (a copy)."""
        return self._z.copy()

    def log_state(self) -> Mapping[str, NDArray[np.float64]]:
        """``{"gains": k(t), "integral": z(t)}``, the live arrays (the logger copies them)."""
        return {"gains": self._k, "integral": self._z}

    def reset(self) -> None:
        """Back to the initial gains and a zero integral."""
        self._k[:] = self._k0
        self._z[:] = 0.0
        self._k_prev[:] = self._k0
        self._z_prev[:] = 0.0

    def _step(self, error: ArrayLike, dt: float) -> NDArray[np.float64]:
        """Advance the state by one step and return u(t) (a new array)."""
        if type(error) is np.ndarray and error.dtype == np.float64:
            e = error
        else:
            try:
                e = np.asarray(error, dtype=float)
            except (TypeError, ValueError, OverflowError):
                raise GainError(f"error must be {self.dim} numbers, got {shown(error)}") from None
        if e.shape != self._shape:
            raise GainError(f"error must have shape ({self.dim},), got {e.shape}")
        try:
            ok = 0.0 < dt < math.inf
        except TypeError:
            ok = False
        if not ok:
            raise GainError(f"AdaptiveGain needs a finite dt > 0 [s], got {shown(dt)}")
        self._k_prev[:] = self._k
        self._z_prev[:] = self._z
        norms = np.sqrt(np.bincount(self._owner, weights=e * e, minlength=len(self.blocks)))
        d = np.maximum(norms - self.tolerance, 0.0)
        np.minimum(self._k + self.rate * d * d * dt, min(self.gain_max, STEP_GAIN / dt),
                   out=self._k)
        kc = self._k[self._owner]
        u = kc * e
        if self.integral_time > 0.0:
            self._z += e * dt
            # no bound while a gain is 0 (its integral command is 0 whatever z)
            zmax = np.divide(self.integral_max * self.integral_time, kc,
                             out=np.full(self._shape, np.inf), where=kc > 0.0)
            np.clip(self._z, -zmax, zmax, out=self._z)
            u += kc * self._z / self.integral_time
        return u

    def __call__(self, error: ArrayLike, dt: float) -> NDArray[np.float64]:
        """One step: returns u(t) for the error e(t) [task units] and the step dt [s].

        Raises:
            GainError: The error is not numbers of shape (dim,), or dt is not a
                finite number > 0.

        """
        return self._step(error, dt)

    def command_into(
        self, error: NDArray[np.float64], dt: float, feedforward: NDArray[np.float64],
        out: NDArray[np.float64], u: NDArray[np.float64],
    ) -> None:
        """One step like :meth:`__call__`, into the caller's buffers."""
        try:
            bad = feedforward.shape != self._shape or out.shape != self._shape or (
                u.shape != self._shape)
        except AttributeError:  # not arrays
            bad = True
        if bad:
            shapes = tuple(getattr(b, "shape", None) for b in (feedforward, out, u))
            raise GainError(f"AdaptiveGain: feed-forward, output and command must be arrays of "
                            f"shape {self._shape}, got {', '.join(map(str, shapes))}")
        u[:] = self._step(error, dt)
        np.add(feedforward, u, out=out)

    def command_scaled(self, scale: float) -> None:
        """The stack applied ``scale`` (< 1) times this step's command: undo its updates.

        The gains and the integral return to their values before the step
        (conditional adaptation and integration).
        """
        try:
            scaled = scale < 1.0
        except TypeError:
            raise GainError(f"scale must be a number, got {shown(scale)}") from None
        if scaled:
            self._k[:] = self._k_prev
            self._z[:] = self._z_prev

    def __repr__(self) -> str:
        return (f"AdaptiveGain(dim={self.dim}, blocks={list(self.blocks)}, "
                f"gain_max={self.gain_max}, rate={self.rate}, tolerance={self.tolerance}, "
                f"integral_time={self.integral_time}, integral_max={self.integral_max}, "
                f"seed={self.seed})")
