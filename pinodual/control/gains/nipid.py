"""Neural incremental PID (NI-PID), eqs. (5)-(8) of the paper.

One neuron per error component ``j`` (the paper's six controllers per task are
``NIPID(dim=6, ...)``). At step ``t``, with ``e = e_j(t)``::

    y1 = e(t)                          "integral" input
    y2 = e(t) - e(t-1)                 "proportional" input
    y3 = e(t) - 2 e(t-1) + e(t-2)      "derivative" input
    omega_m = w_m(t-1) / sum_n |w_n(t-1)|                        (7)
    u(t) = u(t-1) + K_PID * sum_m omega_m y_m                    (5)
    w_m(t) = w_m(t-1) + eta_m * e(t) * u(t) * y_m(t)             (8)

with ``eta_1 = eta_i``, ``eta_2 = eta_p``, ``eta_3 = eta_d``, and at the start
``e(t-1) = e(t-2) = 0``, ``u(t-1) = 0``. The controller is incremental and
per-sample: ``dt`` does not enter the equations, so ``K_PID`` is a gain per
step and its effect in continuous time scales with ``1/dt`` (see
docs/reproduction.md).

Options beyond the literal equations (all off by default):

- ``history="first"`` starts the history at ``e(t-1) = e(t-2) = e(0)``, which
  removes the first-step kick of y2 and y3;
- ``u_max`` clamps |u_j| (anti-windup of the accumulated command), and the
  clamped value is what is stored as u(t-1);
- ``gain`` may be a vector (one K_PID per component);
- ``inputs="time-scaled"`` uses ``y1 = e(t) dt``, so that
  ``u = K (omega_1 * integral(e dt) + omega_2 * e + omega_3 * (e(t) - e(t-1)))``:
  the integral action no longer grows as 1/dt and K_PID is a gain in [1/s]
  comparable with the classic K. y3 stays the plain second difference: scaling
  it by 1/dt as well would make the loop algebraically unstable once
  K omega_3 > 1, since in a velocity-resolved loop de/dt = -u (see
  docs/reproduction.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinodual._validate import finite_array, finite_float, integer
from pinodual.control.gains.kernels import NIPID_PARAMS, nipid_step
from pinodual.control.gains.provider import GainProvider, KernelGain
from pinodual.exceptions import GainError

__all__ = ["NIPID", "zero_weights_error"]


def zero_weights_error(component: int) -> GainError:
    """The error of an NI-PID step whose weights sum to zero for ``component``."""
    return GainError(
        f"NI-PID weights sum to zero for component(s) [{component}]: eq. (7) cannot normalise"
    )


class NIPID(GainProvider):
    """Neural incremental PID gain provider (eqs. 5-8), vectorised over components.

    Args:
        dim: Number of error components (one neuron each).
        gain: K_PID, a positive scalar or a vector of ``dim`` positive values.
        eta_i: Learning rate of w1 (the integral input y1).
        eta_p: Learning rate of w2 (the proportional input y2).
        eta_d: Learning rate of w3 (the derivative input y3).
        weights: Initial raw weights, shape (dim, 3), columns [w1, w2, w3]. When
            ``None``, drawn uniformly in [0, 1) from
            ``numpy.random.default_rng(seed)``.
        seed: Seed of the initial weights when ``weights`` is ``None``.
        history: ``"zero"`` (the paper: e(t-1) = e(t-2) = 0 at the start) or
            ``"first"`` (both set to the first error).
        u_max: Optional bound on |u| per component (anti-windup); ``None`` for
            the literal equations.
        inputs: ``"paper"`` (y1 = e, eq. 6) or ``"time-scaled"`` (y1 = e dt).

    Raises:
        GainError: A rate or gain is negative or not finite, ``weights`` has the
            wrong shape or is not finite, or ``history`` is unknown.

    """

    def __init__(
        self,
        dim: int,
        gain: ArrayLike,
        eta_i: float,
        eta_p: float,
        eta_d: float,
        weights: ArrayLike | None = None,
        seed: int | None = None,
        history: Literal["zero", "first"] = "zero",
        u_max: float | None = None,
        inputs: Literal["paper", "time-scaled"] = "paper",
    ) -> None:
        self.dim = integer(dim, "dim", lo=1, exc=GainError)
        K = finite_array(gain, "gain", exc=GainError)
        if K.ndim == 0:
            K = np.full(self.dim, float(K))
        if K.shape != (self.dim,) or np.any(K <= 0):
            raise GainError(f"gain must be a positive scalar or {self.dim} positive values")
        self.gain = K
        self.eta = np.array([finite_float(v, n, lo=0.0, exc=GainError)
                             for v, n in ((eta_i, "eta_i"), (eta_p, "eta_p"), (eta_d, "eta_d"))])
        if history not in ("zero", "first"):
            raise GainError(f"history must be 'zero' or 'first', got {history!r}")
        if inputs not in ("paper", "time-scaled"):
            raise GainError(f"inputs must be 'paper' or 'time-scaled', got {inputs!r}")
        self.history = history
        self.inputs = inputs
        self.u_max = None if u_max is None else finite_float(
            u_max, "u_max", lo=0.0, lo_open=True, exc=GainError)
        self.seed = None if seed is None else integer(seed, "seed", lo=0, exc=GainError)
        if weights is None:
            w0 = np.random.default_rng(self.seed).uniform(0.0, 1.0, size=(self.dim, 3))
        else:
            w0 = finite_array(weights, "weights", (self.dim, 3), exc=GainError)
        self._w0 = w0.copy()
        # Packed state for the compiled step: [w1, w2, w3, e(t-1), e(t-2), u(t-1), K_PID].
        self._S = np.zeros((self.dim, 7))
        self._S[:, :3] = w0
        self._S[:, 6] = self.gain
        self._w = self._S[:, 0:3]
        self._e1 = self._S[:, 3]
        self._e2 = self._S[:, 4]
        self._u = self._S[:, 5]
        self._shape = (self.dim,)
        # [eta_i, eta_p, eta_d, u_max (0: none), s1, s3, started, history "first",
        # time-scaled]: the compiled step reads the last three too (kernels.nipid_prepare).
        self._P = np.array([*self.eta, 0.0 if self.u_max is None else self.u_max, 1.0, 1.0,
                            0.0, float(history == "first"), float(inputs != "paper")])
        assert self._P.shape == (NIPID_PARAMS,)
        self._no_xd = np.zeros(0)

    @property
    def weights(self) -> NDArray[np.float64]:
        """Current raw weights w(t), shape (dim, 3), columns [w1, w2, w3] (a copy)."""
        return self._w.copy()

    @property
    def u(self) -> NDArray[np.float64]:
        """Last command u(t), shape (dim,) (a copy)."""
        return self._u.copy()

    def log_state(self) -> Mapping[str, NDArray[np.float64]]:
        """``{"weights": w(t)}``, the live (dim, 3) raw weights (the logger copies them)."""
        return {"weights": self._w}

    def _prepare(self, error: ArrayLike, dt: float) -> NDArray[np.float64]:
        e = error if type(error) is np.ndarray and error.dtype == np.float64 else (
            np.asarray(error, dtype=float))
        if e.shape != self._shape:
            raise GainError(f"error must have shape ({self.dim},), got {e.shape}")
        if self._P[6] == 0.0:
            self._P[6] = 1.0
            if self.history == "first":
                self._e1[:] = e
                self._e2[:] = e
        if self.inputs != "paper":
            if not dt > 0.0:
                raise GainError(f"time-scaled inputs need dt > 0, got {dt!r}")
            self._P[4] = dt
        return e

    def _bad(self, component: int) -> GainError:
        return zero_weights_error(component)

    def kernel_error(self, component: int) -> GainError:
        """Eq. (7) cannot normalise: the weights of ``component`` sum to zero."""
        return zero_weights_error(component)

    def kernel_gain(self, dim: int) -> KernelGain | None:
        """``("nipid", (S, P))``: the packed state this provider steps, read in place.

        ``None`` for a subclass that overrides :meth:`command_into`.
        """
        if type(self).command_into is not NIPID.command_into:
            return None
        if dim != self.dim:
            raise GainError(f"NIPID of dimension {self.dim} on a task of {dim} rows")
        return KernelGain("nipid", (self._S, self._P))

    def command_into(
        self, error: NDArray[np.float64], dt: float, feedforward: NDArray[np.float64],
        out: NDArray[np.float64], u: NDArray[np.float64],
    ) -> None:
        """One step like :meth:`__call__` in one compiled call, into the caller's buffers.

        Writes u(t) into ``u`` and ``feedforward + u`` into ``out``.
        """
        e = self._prepare(error, dt)
        bad = nipid_step(self._S, self._P, e, feedforward, out, u)
        if bad == -2:
            raise GainError(f"NIPID: feed-forward, output and command must have shape "
                            f"{self._shape}, got {feedforward.shape}, {out.shape}, {u.shape}")
        if bad >= 0:
            raise self._bad(bad)

    def reset(self) -> None:
        """Back to the initial weights, zero history and u(t-1) = 0."""
        self._w[:] = self._w0
        self._e1[:] = 0.0
        self._e2[:] = 0.0
        self._u[:] = 0.0
        self._P[6] = 0.0

    def __call__(self, error: ArrayLike, dt: float) -> NDArray[np.float64]:
        """One NI-PID step: returns u(t) for the error e(t).

        ``dt`` [s] enters only with ``inputs="time-scaled"``.

        Raises:
            GainError: The error has the wrong shape, or sum_n |w_n| = 0 for a
                component (the normalisation of eq. 7 is undefined).

        """
        e = self._prepare(error, dt)
        bad = nipid_step(self._S, self._P, e, self._no_xd, self._no_xd, self._no_xd)
        if bad >= 0:
            raise self._bad(bad)
        return self._u.copy()

    def __repr__(self) -> str:
        return (
            f"NIPID(dim={self.dim}, gain={self.gain.tolist()}, eta_i={self.eta[0]}, "
            f"eta_p={self.eta[1]}, eta_d={self.eta[2]}, seed={self.seed})"
        )
