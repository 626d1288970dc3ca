"""Load URDF models into Pinocchio safely, and read frame placements and Jacobians.

The loader refuses any URDF that declares a DOCTYPE (URDF never needs a DTD,
and entity declarations are how "billion laughs" and external-entity attacks
work), checks that the text is well-formed XML with a ``<robot>`` root, and only
then hands it to Pinocchio.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree
from numpy.typing import NDArray

from pinodual.exceptions import FrameNotFound, ModelError
from pinodual.io import read_input_file

__all__ = [
    "MAX_URDF_BYTES",
    "frame_id",
    "frame_jacobian",
    "frame_placement",
    "load_model",
    "load_model_from_string",
]

MAX_URDF_BYTES = 32 << 20
"""Largest URDF accepted [bytes]."""

_DOCTYPE = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)


def load_model_from_string(text: str | bytes, source: str = "<string>") -> pin.Model:
    """Build a fixed-base Pinocchio model from URDF text.

    Raises:
        ModelError: The text is too large, declares a DOCTYPE or entities, is not
            well-formed XML, has no ``<robot>`` root, or Pinocchio rejects it.

    """
    raw = text.encode("utf-8") if isinstance(text, str) else bytes(text)
    if len(raw) > MAX_URDF_BYTES:
        raise ModelError(f"{source}: URDF is larger than {MAX_URDF_BYTES} bytes")
    if _DOCTYPE.search(raw):
        raise ModelError(f"{source}: URDF declares a DOCTYPE or entities, which is refused")
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False
    )
    try:
        root = etree.fromstring(raw, parser=parser)
    except etree.XMLSyntaxError as exc:
        raise ModelError(f"{source}: not well-formed XML ({exc})") from None
    if root is None or root.tag != "robot":
        tag = None if root is None else root.tag
        raise ModelError(f"{source}: root element is {tag!r}, expected 'robot'")
    try:
        xml = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ModelError(f"{source}: URDF is not UTF-8 text") from None
    try:
        return pin.buildModelFromXML(xml)
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"{source}: Pinocchio cannot build the model ({first})") from None


def load_model(path: str | Path) -> pin.Model:
    """Build a fixed-base Pinocchio model from a URDF file (see :func:`load_model_from_string`).

    Raises:
        ModelError: The file is missing, unreadable, or not a valid URDF.

    """
    try:
        raw = read_input_file(path, MAX_URDF_BYTES)
    except OSError as exc:
        raise ModelError(f"{path}: {exc.strerror}") from None
    return load_model_from_string(raw, source=str(path))


def frame_id(model: pin.Model, name: str) -> int:
    """Index of frame ``name``.

    Raises:
        FrameNotFound: No such frame; the error lists the frames the model has.

    """
    if not model.existFrame(name):
        raise FrameNotFound(name, [f.name for f in model.frames])
    return int(model.getFrameId(name))


def frame_placement(
    model: pin.Model, data: pin.Data, q: NDArray[np.float64], name: str
) -> pin.SE3:
    """World placement of frame ``name`` at configuration ``q`` (runs forward kinematics)."""
    fid = frame_id(model, name)
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[fid].copy()


def frame_jacobian(
    model: pin.Model,
    data: pin.Data,
    q: NDArray[np.float64],
    name: str,
    reference: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED,
) -> NDArray[np.float64]:
    """6 x nv Jacobian of frame ``name``, rows [v; w], in Pinocchio's ``reference`` frame.

    With the default ``LOCAL_WORLD_ALIGNED`` the twist is that of the frame's
    origin, expressed in world axes.
    """
    fid = frame_id(model, name)
    return np.array(pin.computeFrameJacobian(model, data, q, fid, reference))
