"""Deprecated names and arguments: one warning, and former calls that keep working.

A name or argument that pinodual renames or moves keeps working for one release
and raises a :class:`DeprecationWarning` that names its replacement; CHANGELOG.md
lists every one. :func:`keyword_options` keeps the former positional calls of a
function whose options became keyword-only: they bind exactly as they did before
(by the former parameter names, in the former order), never to another
parameter.
"""

from __future__ import annotations

import functools
import inspect
import warnings
from collections.abc import Callable, Mapping
from typing import Any, TypeVar, cast

from pinodual.exceptions import ArgumentTypeError

__all__ = ["REMOVAL", "deprecated", "keyword_options"]

REMOVAL = "the next release removes it"
"""When a deprecated form goes away (the end of every deprecation message)."""

F = TypeVar("F", bound=Callable[..., Any])


def deprecated(message: str, stacklevel: int = 3) -> None:
    """Raise a :class:`DeprecationWarning` ``"<message>; <REMOVAL>"``.

    ``stacklevel`` 3 points at the caller of the function that calls this one.
    """
    warnings.warn(f"{message}; {REMOVAL}", DeprecationWarning, stacklevel=stacklevel)


def keyword_options(*former: str, renamed: Mapping[str, str] | None = None
                    ) -> Callable[[F], F]:
    """Keep the former calls of a function whose options are now keyword-only.

    The decorated function's signature is the new one (``inspect.signature``
    shows it); its positional parameters are the positional core.

    Args:
        former: The names, in their former order, of the parameters that used to
            follow the positional core. A call that passes more positional
            arguments than the core binds them to these names, as the former
            signature did, with a DeprecationWarning; more than the former
            signature took raises :class:`~pinodual.errors.ArgumentTypeError`.
        renamed: Former keyword -> its new name. The former keyword (or the
            former positional parameter of that name) still works, with a
            DeprecationWarning; both at once raise ArgumentTypeError.

    """
    names = dict(renamed or {})

    def decorate(func: F) -> F:
        params = list(inspect.signature(func).parameters.values())
        core = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        method = bool(core) and core[0].name == "self"
        n_core = len(core)

        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            if method and args:
                where = f"{type(args[0]).__name__}()" if func.__name__ == "__init__" \
                    else f"{func.__qualname__}()"
            else:
                where = f"{func.__qualname__}()"
            if len(args) > n_core:
                extra = args[n_core:]
                if len(extra) > len(former):
                    most = n_core + len(former) - int(method)
                    raise ArgumentTypeError(f"{where} takes at most {most} positional arguments "
                                            f"({len(args) - int(method)} given)")
                moved = []
                for name, value in zip(former, extra, strict=False):
                    key = names.get(name, name)
                    if key in kwargs or name in kwargs:
                        raise ArgumentTypeError(f"{where} got two values for '{key}'")
                    kwargs[key] = value
                    moved.append(key)
                args = args[:n_core]
                deprecated(f"{where}: passing {', '.join(moved)} by position is deprecated; "
                           f"pass {'them' if len(moved) > 1 else 'it'} by keyword "
                           f"({', '.join(f'{k}=...' for k in moved)})")
            for old, new in names.items():
                if old in kwargs:
                    if new in kwargs:
                        raise ArgumentTypeError(f"{where} got both '{old}' (its former name) "
                                                f"and '{new}'")
                    kwargs[new] = kwargs.pop(old)
                    deprecated(f"{where}: the keyword '{old}' is deprecated; use '{new}'")
            return func(*args, **kwargs)

        return cast(F, wrapper)

    return decorate
