"""The gain-provider interface: how a task turns its error into a command."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from pinodual.exceptions import ArgumentTypeError, GainError

if TYPE_CHECKING:
    from pinodual.control.compiled import CompiledGain

__all__ = ["CommandWriter", "GainProvider", "KernelGain", "default_command_writer"]

_ndarray = np.ndarray
_F64 = np.dtype(np.float64)


class KernelGain(NamedTuple):
    """How the stack's compiled step applies a provider (:meth:`GainProvider.kernel_gain`).

    Built-in providers are ``"fixed"`` or ``"nipid"``; a user provider is
    ``"compiled"``, made with :meth:`KernelGain.compiled` from a function compiled by
    :func:`~pinodual.control.compiled.compiled_gain`.

    Attributes:
        kind: ``"fixed"`` (``u = K e``, K one gain per component), ``"nipid"`` or
            ``"compiled"``.
        arrays: ``(K,)`` of shape (dim,) for ``"fixed"``; ``(S, P)`` for
            ``"nipid"``, the provider's own packed state (dim x 7) and parameters
            (see :func:`pinodual.control.gains.kernels.nipid_step`), stepped in place;
            ``(state,)`` for ``"compiled"``, the provider's 1-D float64 state.
        function: The compiled gain function (``"compiled"``).

    """

    kind: Literal["fixed", "nipid", "compiled"]
    arrays: tuple[NDArray[np.float64], ...]
    function: CompiledGain | None = None

    @classmethod
    def compiled(cls, function: CompiledGain, state: NDArray[np.float64] | None = None
                 ) -> KernelGain:
        """A user provider's description: ``function`` (from ``compiled_gain``) and its state.

        ``state`` (1-D float64, C-contiguous; none: an empty array) is the
        provider's own array, read and written in place by the function at every
        step (its parameters and memory).

        Raises:
            ArgumentTypeError: ``function`` is not a ``CompiledGain``.
            GainError: ``state`` is not a 1-D float64 C-contiguous array.

        """
        from pinodual.control.compiled import CompiledGain

        if not isinstance(function, CompiledGain):
            raise ArgumentTypeError("function must be a function compiled by "
                                    "pinodual.control.compiled.compiled_gain, got "
                                    f"{type(function).__name__}")
        if state is None:
            state = np.zeros(0)
        if (type(state) is not np.ndarray or state.dtype != np.float64 or state.ndim != 1
                or not state.flags.c_contiguous):
            raise GainError(f"state must be a 1-D C-contiguous float64 numpy array, got "
                            f"{type(state).__name__} {getattr(state, 'dtype', '')} of shape "
                            f"{np.shape(state)}")
        return cls("compiled", (state,), function)


class GainProvider(ABC):
    """Maps a task error to the task-space command ``u`` that eq. (4)/(9) adds to xdot_d.

    A provider is called once per control step, in time order::

        u = provider(error, dt)

    with ``error`` the task error at this step (shape (dim,), the task's units:
    metres and radians for pose tasks) and ``dt`` the step [s]. ``u`` has the
    shape of ``error`` and the units of a task velocity (m/s, rad/s).

    Subclasses implement :meth:`__call__`, and :meth:`reset` when they hold
    state. The rest has defaults:

    - :attr:`dim`: the error dimension the provider is built for, or ``None``
      for any (a task checks it against its own dimension);
    - :meth:`command_into`: the stack's fast path, writing u and
      ``feedforward + u`` into the stack's buffers (a stack runs the default one
      as :func:`default_command_writer`, bound to the task's rows);
    - :meth:`log_state`: internal state to record at every step
      (:func:`pinodual.simulate` stores it in ``Result.gain_state``);
    - :meth:`command_scaled`: told the factor of each step in which a
      :class:`~pinodual.TaskStack` with ``JointVelocityLimits(arm,
      method="scale-levels")`` scaled the provider's command to keep the joint
      speeds within the limits;
    - :attr:`limits_joint_speed` (deprecated; the stack warns when a provider
      sets it): a provider that sets the flag asks the stack holding it for
      that scaling at the model's velocity limits (the stack reads the flag when
      it builds its step: at construction and after a task's gain or target is
      replaced); the next release removes it;
    - :meth:`kernel_gain`: the description the stack's compiled step uses for
      built-in providers and for user providers with a compiled gain function
      (:meth:`KernelGain.compiled`); ``None`` (the default) keeps :meth:`command_into`;
    - :meth:`kernel_error`: the error the stack raises when the compiled step
      could not apply the provider to a component.
    """

    dim: int | None = None
    limits_joint_speed: bool = False

    @abstractmethod
    def __call__(self, error: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
        """Command u for this step's ``error``; ``dt`` [s] is the step."""

    def reset(self) -> None:  # noqa: B027 - optional hook, stateless providers keep it
        """Forget all state (error history, integrators, learnt weights); none by default."""

    def command_into(
        self,
        error: NDArray[np.float64],
        dt: float,
        feedforward: NDArray[np.float64],
        out: NDArray[np.float64],
        u: NDArray[np.float64],
    ) -> None:
        """One step like :meth:`__call__`, into buffers of the caller (shape of ``error``).

        Writes the command into ``u`` and ``feedforward + u`` into ``out``.

        Raises:
            GainError: The command is not numbers or does not have the shape of ``error``.

        """
        if type(self).kernel_gain is not GainProvider.kernel_gain:
            spec = self.kernel_gain(error.shape[0])
            if spec is not None and spec.kind == "compiled":
                self._compiled_command_into(spec, error, dt, feedforward, out, u)
                return
        try:
            command = np.asarray(self(error, dt), dtype=float)
        except (TypeError, ValueError):
            raise GainError(f"{type(self).__name__} returned a command that is not "
                            "numbers") from None
        if command.shape != error.shape:
            raise GainError(f"{type(self).__name__} returned a command of shape "
                            f"{command.shape} for an error of shape {error.shape}")
        np.copyto(u, command)
        np.add(feedforward, command, out=out)

    def _compiled_command_into(
        self, spec: KernelGain, error: NDArray[np.float64], dt: float,
        feedforward: NDArray[np.float64], out: NDArray[np.float64], u: NDArray[np.float64],
    ) -> None:
        """:meth:`command_into` through the provider's compiled gain function (as the stack)."""
        assert spec.function is not None
        for what, buf in (("feed-forward", feedforward), ("output", out), ("command", u)):
            if buf.shape != error.shape:
                raise GainError(f"{type(self).__name__}: {what} has shape {buf.shape}, "
                                f"expected {error.shape}")
        bad = spec.function(float(dt), error, spec.arrays[0], u)
        if bad >= 0:
            raise self.kernel_error(int(bad))
        np.add(feedforward, u, out=out)

    def command_scaled(self, scale: float) -> None:  # noqa: B027 - optional hook
        """Told that the step's command was applied times ``scale`` in [0, 1) (speed limits).

        Called by a :class:`~pinodual.TaskStack` after :meth:`command_into`, in
        the same step, when it scaled the task's command; nothing by default.
        """
    def kernel_gain(self, dim: int) -> KernelGain | None:
        """How the stack's compiled step applies this provider to ``dim`` rows, or ``None``.

        ``None`` (the default, and what every user provider inherits) means the
        stack calls :meth:`command_into` at each step (the default one as
        :func:`default_command_writer`, bound to the task's rows). A user provider returns
        ``KernelGain.compiled(function, state)`` to have the stack's compiled step
        run its compiled gain function (docs/api.md, "A compiled user gain");
        :meth:`command_into` then runs it too.
        """
        return None

    def kernel_error(self, component: int) -> GainError:
        """The error for a compiled step that could not apply this provider to ``component``.

        The stack raises it when its compiled step (which applies the providers
        that :meth:`kernel_gain` describes) stops at this provider's row
        ``component`` (0-based); :class:`~pinodual.NIPID` says that its weights sum
        to zero there.
        """
        return GainError(f"{type(self).__name__} could not compute the command of "
                         f"component {component}")

    def log_state(self) -> Mapping[str, NDArray[np.float64]]:
        """Internal state after the last step, by name (arrays are copied by the logger).

        Empty by default; :class:`~pinodual.NIPID` reports ``{"weights": w}``,
        shape (dim, 3).
        """
        return {}


CommandWriter = Callable[[float], None]
"""``command(dt)``: a provider's command for a step of ``dt`` [s], into rows bound to it."""

_DEFAULTS = ("command_into", "kernel_gain")


def default_command_writer(provider: GainProvider, error: NDArray[np.float64],
                           feedforward: NDArray[np.float64], out: NDArray[np.float64],
                           u: NDArray[np.float64]) -> CommandWriter | None:
    """The default :meth:`GainProvider.command_into` with its rows bound, or ``None``.

    For a provider that keeps :class:`GainProvider`'s ``command_into`` and
    ``kernel_gain`` (its class overrides neither and its instance replaces
    neither), ``command(dt)`` is ``provider.command_into(error, dt, feedforward,
    out, u)``: it calls ``provider(error, dt)``, raises the same errors for a
    command that is not numbers or not of the shape of ``error``, and writes the
    same ``u`` and ``out = feedforward + u``, with the rows' shapes checked here,
    once, instead of at every call. A :class:`~pinodual.TaskStack` binds one to
    each such provider's rows of each task when it plans its step; ``None`` for
    any other provider (the stack then calls its ``command_into``).

    Raises:
        GainError: A row buffer is not a 1-D float64 array of the shape of ``error``.

    """
    cls = type(provider)
    if any(getattr(cls, name) is not getattr(GainProvider, name) or name in vars(provider)
           for name in _DEFAULTS):
        return None
    shape = np.shape(error)
    for what, buf in (("error", error), ("feed-forward", feedforward), ("output", out),
                      ("command", u)):
        if (type(buf) is not _ndarray or buf.dtype != np.float64 or buf.ndim != 1
                or buf.shape != shape):
            raise GainError(f"{cls.__name__}: {what} has shape {np.shape(buf)}, expected "
                            f"{shape} (1-D float64)")
    asarray, add = np.asarray, np.add

    def command(dt: float) -> None:
        try:
            c = provider(error, dt)
            if type(c) is not _ndarray or c.dtype is not _F64:
                c = asarray(c, dtype=float)
        except (TypeError, ValueError):
            raise GainError(f"{type(provider).__name__} returned a command that is not "
                            "numbers") from None
        if c.shape != shape:
            raise GainError(f"{type(provider).__name__} returned a command of shape "
                            f"{c.shape} for an error of shape {shape}")
        u[...] = c  # shapes equal, c float64: np.copyto(u, c), without its argument parsing
        add(feedforward, c, out)
    return command
