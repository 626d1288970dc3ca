"""User functions on the compiled step: a task's terms and a provider's command, in numba.

A :class:`~pinodual.TaskStack` runs its built-in tasks and gains inside one
compiled call per step (:func:`pinodual.control._kernels.stack_step`). A user task
or gain provider joins that call by describing itself with a function compiled by
:func:`compiled_terms` or :func:`compiled_gain` (``Task.kernel_terms`` returns
``KernelTerms.compiled(...)``, ``GainProvider.kernel_gain`` returns
``KernelGain.compiled(...)``; docs/api.md, "A compiled user task"). The stack then
calls it at every step through its address, between the kinematics and the solve,
with no Python in between.

The functions are written in the subset of Python that ``numba.njit`` compiles and
write into the arrays they are given:

``terms(t, H, J, q, frames, params, e, J_task, xd) -> bool``
    ``t`` [s]; ``H`` (k x 4 x 4) the state's placements H_wf [m] and ``J``
    (k x 6 x nv) its ``LOCAL_WORLD_ALIGNED`` Jacobians (``J_f qdot = [v; w]`` in
    world axes), ``q`` (nq,) [rad]; ``frames`` (int64) the indices in H and J of
    the task's ``frames``, in their order; ``params`` the float64 array the task
    handed over, read in place (writing into it is seen at the next step). Writes
    the error ``e`` (dim,), the Jacobian ``J_task`` (dim x nv) and the feed-forward
    ``xd`` (dim,); returns True, or False when it cannot (the stack then raises a
    DimensionError naming the task).

``gain(dt, e, state, u) -> int``
    ``dt`` [s], ``e`` the task error (dim,), ``state`` the float64 array the provider
    handed over (its parameters and memory, read and written in place). Writes the
    command ``u`` (dim,); returns -1, or the first component it could not compute
    (the stack then raises the provider's ``kernel_error(component)``). The stack
    adds the feed-forward itself (``r = xd + u``).

Each is compiled once per process, when a stack first plans it (about a second).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from llvmlite import ir
from numba import carray, cfunc, njit, types
from numba.core.registry import CPUDispatcher
from numba.extending import intrinsic

from pinodual.exceptions import ArgumentTypeError
from pinodual.kinematics.kernels import as_f64_pointer, as_i64_pointer

__all__ = ["GAIN_SIGNATURE", "TERMS_SIGNATURE", "CompiledGain", "CompiledTerms", "call_address",
           "compiled_gain", "compiled_terms"]

TERMS_SIGNATURE = types.int64(types.float64, *([types.int64] * 14))
"""C signature of a compiled terms function's wrapper: t, then the addresses of H, J, q,
frames, params, e, J_task, xd, then k, nv, nq, len(frames), len(params), dim."""
GAIN_SIGNATURE = types.int64(types.float64, *([types.int64] * 5))
"""C signature of a compiled gain function's wrapper: dt, then the addresses of e,
state, u, then dim, len(state)."""


def _call_address(typingctx: Any, address: Any, args: Any) -> Any:
    if not (isinstance(address, types.Integer) and isinstance(args, types.BaseTuple)):
        return None
    arg_types: list[Any] = list(args)  # type: ignore[call-overload]
    if not all(isinstance(a, (types.Integer, types.Float)) for a in arg_types):
        return None
    kinds = [types.float64 if isinstance(a, types.Float) else types.int64 for a in arg_types]

    def codegen(context, builder, signature, llargs):  # type: ignore[no-untyped-def]
        fnty = ir.FunctionType(ir.IntType(64), [context.get_value_type(k) for k in kinds])
        addr = context.cast(builder, llargs[0], signature.args[0], types.int64)
        fn = builder.inttoptr(addr, fnty.as_pointer())
        values = [context.cast(builder, builder.extract_value(llargs[1], i), arg_types[i],
                               kinds[i]) for i in range(len(kinds))]
        return builder.call(fn, values)

    return types.int64(address, args), codegen


call_address: Any = intrinsic(_call_address)
"""``call_address(address, args)``, in compiled code: call the C function at ``address``
with the ints and floats of the tuple ``args``, returning its int64. The function
takes int64 and double arguments in the order of ``args`` (a :data:`TERMS_SIGNATURE`
or :data:`GAIN_SIGNATURE` wrapper)."""


def _jitted(function: Callable[..., Any], what: str) -> Any:
    if isinstance(function, CPUDispatcher):
        return function
    if not callable(function):
        raise ArgumentTypeError(f"{what} must be a function, got {type(function).__name__}")
    return njit(nogil=True, error_model="numpy")(function)


class _Compiled:
    """A user function, numba-compiled, and its C-callable wrapper (made on first use).

    Pickled and copied by reference when it is a module attribute (a decorated
    function), else rebuilt from the Python function.
    """

    def __init__(self, function: Callable[..., Any], what: str) -> None:
        self.function = _jitted(function, what)
        py_func = self.function.py_func
        self.name = getattr(py_func, "__name__", "function")
        self.__module__ = getattr(py_func, "__module__", __name__)
        self.__qualname__ = getattr(py_func, "__qualname__", self.name)
        self._wrapper: Any = None

    def __call__(self, *args: Any) -> Any:
        """Call the compiled function (from Python, on arrays)."""
        return self.function(*args)

    def __reduce__(self) -> Any:
        module = sys.modules.get(self.__module__)
        if module is not None and getattr(module, self.__qualname__, None) is self:
            return self.__qualname__
        return (type(self), (self.function.py_func,))


class CompiledTerms(_Compiled):
    """A task's terms function for the compiled step (made by :func:`compiled_terms`).

    Attributes:
        function: The numba-compiled function, callable from Python with arrays.
        name: The Python function's name.

    """

    def __init__(self, function: Callable[..., Any]) -> None:
        super().__init__(function, "a compiled terms function")

    @property
    def address(self) -> int:
        """Address of the C-callable wrapper (:data:`TERMS_SIGNATURE`), compiled on first use."""
        if self._wrapper is None:
            fn = self.function

            def wrapper(t, Hp, Jp, qp, fp, pp, ep, Jtp, xdp, k, nv, nq, nf, npar, dim):  # type: ignore[no-untyped-def]
                ok = fn(t, carray(as_f64_pointer(Hp), (k, 4, 4)),
                        carray(as_f64_pointer(Jp), (k, 6, nv)),
                        carray(as_f64_pointer(qp), (nq,)),
                        carray(as_i64_pointer(fp), (nf,)),
                        carray(as_f64_pointer(pp), (npar,)),
                        carray(as_f64_pointer(ep), (dim,)),
                        carray(as_f64_pointer(Jtp), (dim, nv)),
                        carray(as_f64_pointer(xdp), (dim,)))
                return 1 if ok else 0

            self._wrapper = cfunc(TERMS_SIGNATURE, nogil=True, error_model="numpy")(wrapper)
        return int(self._wrapper.address)

    def __repr__(self) -> str:
        return f"compiled_terms({self.name})"


class CompiledGain(_Compiled):
    """A provider's command function for the compiled step (made by :func:`compiled_gain`).

    Attributes:
        function: The numba-compiled function, callable from Python with arrays.
        name: The Python function's name.

    """

    def __init__(self, function: Callable[..., Any]) -> None:
        super().__init__(function, "a compiled gain function")

    @property
    def address(self) -> int:
        """Address of the C-callable wrapper (:data:`GAIN_SIGNATURE`), compiled on first use."""
        if self._wrapper is None:
            fn = self.function

            def wrapper(dt, ep, sp, up, dim, ns):  # type: ignore[no-untyped-def]
                return fn(dt, carray(as_f64_pointer(ep), (dim,)),
                          carray(as_f64_pointer(sp), (ns,)),
                          carray(as_f64_pointer(up), (dim,)))

            self._wrapper = cfunc(GAIN_SIGNATURE, nogil=True, error_model="numpy")(wrapper)
        return int(self._wrapper.address)

    def __repr__(self) -> str:
        return f"compiled_gain({self.name})"


def compiled_terms(function: Callable[..., Any]) -> CompiledTerms:
    """Compile ``terms(t, H, J, q, frames, params, e, J_task, xd) -> bool`` for the stack.

    A decorator; the module docstring gives the arguments. The result is what
    ``KernelTerms.compiled`` takes.

    Raises:
        ArgumentTypeError: ``function`` is not a function.

    """
    return CompiledTerms(function)


def compiled_gain(function: Callable[..., Any]) -> CompiledGain:
    """Compile ``gain(dt, e, state, u) -> int`` for the stack.

    A decorator; the module docstring gives the arguments. The result is what
    ``KernelGain.compiled`` takes.

    Raises:
        ArgumentTypeError: ``function`` is not a function.

    """
    return CompiledGain(function)
