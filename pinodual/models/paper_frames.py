"""The paper's frames {1}..{4}: frame numbers to the model's frame names.

Frames (the paper's Fig. 1), each a frame of the Pinocchio model, named in
``arm.frames`` (the defaults are those of the generated models, :data:`FRAMES`):

=====  ==========  ==========================================
frame  default     what
=====  ==========  ==========================================
{1}    ``a_base``  base of arm A (DH frame 0 of arm A)
{2}    ``a_ee``    end effector of arm A (DH frame 7 of arm A)
{3}    ``b_ee``    end effector of arm B
{4}    ``b_base``  base of arm B
=====  ==========  ==========================================

:data:`ROLES` names the keyword that gives each frame (``DualArm.from_urdf(a_ee=...)``),
for the messages. A frame argument of a :class:`~pinodual.DualArm` method is a frame
name or one of these numbers (:func:`resolve_frame`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from pinodual._validate import shown
from pinodual.exceptions import ArgumentTypeError, ModelError
from pinodual.models.candidates import missing_frames

__all__ = ["FRAMES", "ROLES", "check_frames", "frame_map", "resolve_frame"]

FRAMES = {1: "a_base", 2: "a_ee", 3: "b_ee", 4: "b_base"}
"""The paper's frame numbers and the default model frame names they map to."""

ROLES = {1: "a_base", 2: "a_ee", 3: "b_ee", 4: "b_base"}
"""The paper's frame numbers and the keyword naming each frame."""


def frame_map(frames: Mapping[int, str] | None) -> dict[int, str]:
    """``frames`` (default :data:`FRAMES`) as a dict of the numbers 1..4 to frame names.

    Raises:
        ModelError: ``frames`` is not a mapping of exactly 1, 2, 3 and 4.
        ArgumentTypeError: A frame name is not a str.

    """
    try:
        names = dict(FRAMES) if frames is None else \
            {int(k): v for k, v in frames.items()}
    except (AttributeError, TypeError, ValueError):
        raise ModelError(f"frames must map 1, 2, 3 and 4 to frame names, got {shown(frames)}"
                         ) from None
    if sorted(names) != [1, 2, 3, 4]:
        raise ModelError(f"frames must map 1, 2, 3 and 4 to frame names, got {names}")
    for k, v in names.items():
        if not isinstance(v, str):
            raise ArgumentTypeError(f"frames[{k}] must be a frame name (str), "
                                    f"got {type(v).__name__}")
    return names


def check_frames(model: pin.Model, frames: Mapping[int, str]) -> None:
    """Raise FrameNotFound naming each of frames {1}..{4} that ``model`` lacks, with its role."""
    missing_frames(model, [(frames[k], f"{ROLES[k]}, frame {{{k}}}") for k in sorted(frames)])


def resolve_frame(frames: Mapping[int, str], frame: str | int) -> str:
    """The frame name of ``frame``: a name as is, a paper frame number 1..4 by ``frames``.

    Raises:
        ModelError: A number other than 1, 2, 3 or 4.
        ArgumentTypeError: Neither a str nor an integer (a bool is not one).

    """
    if isinstance(frame, (int, np.integer)) and not isinstance(frame, bool):
        if int(frame) not in frames:
            raise ModelError(f"paper frame number must be 1, 2, 3 or 4, got {frame}")
        return frames[int(frame)]
    if not isinstance(frame, str):
        raise ArgumentTypeError(f"frame must be a frame name or a paper frame number "
                                f"1..4, got {type(frame).__name__}")
    return frame
