"""A joint or frame name that a model lacks: the message lists the valid choices.

Every such message has the same shape, on one line: what is missing, the
closest names of the model (:func:`closest`: up to 5, by ``difflib`` ratio,
then by substring), then the model's names (:func:`listing`: the first 40 and
how many there are in all). :func:`missing_frames` raises
:class:`~pinodual.FrameNotFound` for frames, :func:`unknown_joint` builds the
:class:`~pinodual.ModelError` for a joint.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence

import pinocchio as pin

from pinodual.exceptions import FrameNotFound, ModelError

__all__ = ["closest", "listing", "missing_frames", "unknown_joint"]


def closest(name: str, names: Sequence[str]) -> list[str]:
    """Up to 5 of ``names`` closest to ``name`` (difflib ratio, then substrings)."""
    close = difflib.get_close_matches(name, list(names), n=5, cutoff=0.6)
    low = name.lower()
    for other in names:
        if len(close) >= 5:
            break
        if other not in close and low and (low in other.lower() or other.lower() in low):
            close.append(other)
    return close


def listing(what: str, names: Sequence[str], limit: int = 40) -> str:
    """``"{what} are: a, b, ..."``: the first ``limit`` names, then how many in all."""
    shown = ", ".join(names[:limit])
    more = "" if len(names) <= limit else f", ... ({len(names)} in all)"
    return f"{what} are: {shown}{more}"


def missing_frames(model: pin.Model, wanted: Sequence[tuple[str, str]]) -> None:
    """Raise FrameNotFound if a ``(name, role)`` frame is missing, listing candidates.

    The message names every missing frame with its role (the keyword or frame
    number it was given for), the closest names of the model, then all frames.
    """
    missing = [(n, r) for n, r in wanted if not model.existFrame(n)]
    if not missing:
        return
    frames = [f.name for f in model.frames]
    exc = FrameNotFound(missing[0][0], frames)
    hints = []
    for name, _ in missing:
        close = closest(name, frames)
        if close:
            to = "" if len(missing) == 1 else f" to {name}"
            hints.append(f"closest{to}: {', '.join(close)}; ")
    shown = ", ".join(f"{n} ({r})" for n, r in missing)
    exc.args = (f"the model lacks frame(s) {shown}; {''.join(hints)}"
                f"{listing('frames', frames)}",)
    raise exc


def unknown_joint(what: str, name: str, names: Sequence[str]) -> ModelError:
    """``{what} '{name}' not found``, the closest names, then every joint, on one line."""
    close = closest(name, names)
    hint = f"closest: {', '.join(close)}; " if close else ""
    return ModelError(f"{what} '{name}' not found; {hint}{listing('joints', names)}")
