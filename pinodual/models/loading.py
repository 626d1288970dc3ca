"""Load URDF models into Pinocchio safely, and read frame placements and Jacobians.

Before Pinocchio sees a URDF, the loader

1. decodes it (a byte-order mark, the XML declaration's ``encoding``, or
   UTF-8), refusing text that does not decode;
2. refuses any DOCTYPE or entity declaration outside comments (URDF never
   needs a DTD, and entities are how "billion laughs" and external-entity
   attacks work), before any XML parsing;
3. parses it with lxml (no DTD, no entities, no network, lxml's default depth
   limit) and checks the ``<robot>`` root;
4. checks the joints on the parsed XML: at most :data:`MAX_URDF_JOINTS`
   ``<joint>`` elements, no ``<mimic>`` joints (not supported), lower position
   limit not above the upper one, a velocity limit that is a number > 0, and a
   finite, non-zero axis;
5. checks that no mesh file lies outside the allowed folders (see
   :func:`resolve_meshes`); package folders follow the rule of
   :func:`package_folder`, and a mesh opened for the visual geometry must have
   one of the :data:`MESH_EXTENSIONS`.

Each refusal is a :class:`~pinodual.ModelError` with a one-line message that
names the URDF and, where it applies, the joint or the mesh.
"""

from __future__ import annotations

import codecs
import math
import os
import re
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import NamedTuple

import pinocchio as pin
from lxml import etree

from pinodual._validate import file_path, folders
from pinodual.exceptions import ArgumentTypeError, FrameNotFound, ModelError
from pinodual.io import read_input_file
from pinodual.models.native_stderr import parse_quietly
from pinodual.models.xml_screen import markup_declaration

__all__ = [
    "MAX_URDF_BYTES",
    "MAX_URDF_JOINTS",
    "MESH_EXTENSIONS",
    "SYSTEM_FOLDERS",
    "MimicJoint",
    "check_mesh_extension",
    "decode_urdf",
    "frame_id",
    "given_package_dirs",
    "load_model_from_string",
    "load_urdf_file",
    "mimic_joints",
    "package_dirs",
    "package_folder",
    "parse_urdf",
    "resolve_meshes",
    "urdf_with_checked_meshes",
]

MAX_URDF_BYTES = 32 << 20
"""Largest URDF accepted [bytes]."""

MAX_URDF_JOINTS = 256
"""Largest number of ``<joint>`` elements (children of ``<robot>``) a URDF may have."""

MESH_EXTENSIONS = (".dae", ".glb", ".gltf", ".obj", ".off", ".ply", ".stl")
"""Extensions (any case) of the mesh files the visual geometry opens: formats that both
Pinocchio's reader (assimp) and the viewer's (trimesh) read."""

SYSTEM_FOLDERS = ("boot", "dev", "etc", "proc", "run", "sys")
"""Top-level folders that no package folder may be or lie in (see :func:`package_folder`)."""

_BOMS = (
    (codecs.BOM_UTF32_LE, "utf-32-le"),
    (codecs.BOM_UTF32_BE, "utf-32-be"),
    (codecs.BOM_UTF8, "utf-8"),
    (codecs.BOM_UTF16_LE, "utf-16-le"),
    (codecs.BOM_UTF16_BE, "utf-16-be"),
)
# Without a byte-order mark, the first characters "<?" tell UTF-16/32 apart (XML 1.0, App. F).
_SIGNATURES = (
    (b"\x00\x00\x00<", "utf-32-be"),
    (b"<\x00\x00\x00", "utf-32-le"),
    (b"\x00<\x00?", "utf-16-be"),
    (b"<\x00?\x00", "utf-16-le"),
)
_DECLARED = re.compile(
    rb"""^<\?xml[^>]*?\sencoding\s*=\s*["']([A-Za-z][A-Za-z0-9._-]{0,39})["']""")
_DECLARATION = re.compile(r"^<\?xml\b[^>]*\?>")
_MOVING = ("revolute", "continuous", "prismatic", "planar")
_LIMITED = ("revolute", "prismatic")


def decode_urdf(text: str | bytes, source: str = "<string>") -> str:
    """URDF bytes as text: by their byte-order mark, their XML declaration, or UTF-8.

    Returns:
        The text without a byte-order mark or XML declaration (lxml and
        Pinocchio are handed Unicode text).

    Raises:
        ArgumentTypeError: ``text`` is neither str nor bytes (bytearray, memoryview).
        ModelError: The text is larger than :data:`MAX_URDF_BYTES`, names an
            unknown encoding, or does not decode in its encoding.

    """
    if not isinstance(text, (str, bytes, bytearray, memoryview)):
        raise ArgumentTypeError(f"URDF text must be str or bytes, got {type(text).__name__}")
    if isinstance(text, str):
        if len(text) > MAX_URDF_BYTES:
            raise ModelError(f"{source}: URDF is larger than {MAX_URDF_BYTES} bytes")
        try:
            text.encode("utf-8")
        except UnicodeEncodeError:
            raise ModelError(f"{source}: URDF is not valid Unicode text") from None
        decoded = text
    else:
        raw = bytes(text)
        if len(raw) > MAX_URDF_BYTES:
            raise ModelError(f"{source}: URDF is larger than {MAX_URDF_BYTES} bytes")
        encoding, skip = "utf-8", 0
        for bom, name in _BOMS:
            if raw.startswith(bom):
                encoding, skip = name, len(bom)
                break
        else:
            for signature, name in _SIGNATURES:
                if raw.startswith(signature):
                    encoding = name
                    break
            else:
                declared = _DECLARED.match(raw)
                if declared:
                    encoding = declared.group(1).decode("ascii")
        try:
            codecs.lookup(encoding)
            decoded = raw[skip:].decode(encoding)
        except LookupError:
            raise ModelError(f"{source}: URDF declares an unknown encoding {encoding!r}") from None
        except UnicodeDecodeError:
            raise ModelError(f"{source}: URDF is not valid {encoding} text") from None
    return _DECLARATION.sub("", decoded.lstrip("\ufeff"), count=1)


def parse_urdf(
    text: str | bytes, source: str = "<string>", allow_mimic: bool = False
) -> etree._Element:
    """Decode, screen and parse URDF text; returns the ``<robot>`` element.

    Raises:
        ModelError: See the module docstring, steps 1 to 4 (mimic joints are
            accepted with ``allow_mimic``).

    """
    return _screen(text, source, allow_mimic)[1]


def _screen(
    text: str | bytes, source: str, allow_mimic: bool = False
) -> tuple[str, etree._Element]:
    xml = decode_urdf(text, source)
    found = markup_declaration(xml)
    if found is not None and found.startswith("an unterminated"):
        raise ModelError(f"{source}: not well-formed XML ({found})")
    if found is not None:
        raise ModelError(f"{source}: URDF declares a DOCTYPE or entities, which is refused "
                         f"({found})")
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False
    )
    try:
        root = etree.fromstring(xml, parser=parser)
    except (etree.XMLSyntaxError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"{source}: not well-formed XML ({first})") from None
    if root is None or root.tag != "robot":
        tag = None if root is None else root.tag
        raise ModelError(f"{source}: root element is {tag!r}, expected 'robot'")
    _check_joints(root, source, allow_mimic)
    return xml, root


def _number(text: str | None, default: float, where: str, what: str) -> float:
    if text is None:
        return default
    try:
        return float(text)
    except ValueError:
        raise ModelError(f"{where}: {what} is not a number ({text!r})") from None


class MimicJoint(NamedTuple):
    """A URDF ``<mimic>``: the joint follows ``q = multiplier * q_master + offset`` [rad or m]."""

    master: str
    multiplier: float
    offset: float


def mimic_joints(root: etree._Element, source: str = "<string>") -> dict[str, MimicJoint]:
    """The mimic joints of a parsed URDF (see :func:`parse_urdf`), by joint name.

    Raises:
        ModelError: A mimic element has no master joint, or a multiplier or
            offset that is not a finite number.

    """
    _require_root(root)
    out: dict[str, MimicJoint] = {}
    for index, joint in enumerate(root.findall("joint")):
        mimic = joint.find("mimic")
        if mimic is None:
            continue
        name = joint.get("name") or f"#{index}"
        where = f"{source}: joint '{name}'"
        master = mimic.get("joint")
        if not master:
            raise ModelError(f"{where}: its mimic element names no joint")
        mult = _number(mimic.get("multiplier"), 1.0, where, "mimic multiplier")
        off = _number(mimic.get("offset"), 0.0, where, "mimic offset")
        if not (math.isfinite(mult) and math.isfinite(off)):
            raise ModelError(f"{where}: mimic multiplier and offset must be finite")
        out[name] = MimicJoint(master, mult, off)
    return out


def _require_root(root: object) -> None:
    if not isinstance(root, etree._Element):
        raise ArgumentTypeError(f"root must be a parsed URDF element (parse_urdf), "
                                f"got {type(root).__name__}")


def _check_joints(root: etree._Element, source: str, allow_mimic: bool = False) -> None:
    joints = root.findall("joint")
    if len(joints) > MAX_URDF_JOINTS:
        raise ModelError(f"{source}: the URDF has {len(joints)} joints; "
                         f"at most {MAX_URDF_JOINTS} are allowed")
    for index, joint in enumerate(joints):
        name = joint.get("name") or f"#{index}"
        kind = joint.get("type", "")
        where = f"{source}: joint '{name}'"
        if joint.find("mimic") is not None and not allow_mimic:
            raise ModelError(f"{where} is a mimic joint; mimic joints are not supported")
        axis = joint.find("axis")
        if kind in _MOVING and axis is not None:
            parts = (axis.get("xyz") or "1 0 0").split()
            if len(parts) != 3:
                raise ModelError(f"{where}: axis needs 3 numbers, got {axis.get('xyz')!r}")
            xyz = [_number(p, 0.0, where, "axis") for p in parts]
            if not all(math.isfinite(v) for v in xyz):
                raise ModelError(f"{where}: axis must be finite, got {axis.get('xyz')!r}")
            if math.sqrt(sum(v * v for v in xyz)) < 1e-9:
                raise ModelError(f"{where}: axis is zero ({axis.get('xyz')!r})")
        limit = joint.find("limit")
        if limit is None or kind not in _MOVING:
            continue
        lower = _number(limit.get("lower"), 0.0, where, "lower limit")
        upper = _number(limit.get("upper"), 0.0, where, "upper limit")
        if kind in _LIMITED:
            if math.isnan(lower) or math.isnan(upper):
                raise ModelError(f"{where}: position limits must be numbers, "
                                 f"got lower={lower!r}, upper={upper!r}")
            if lower > upper:
                raise ModelError(f"{where}: lower limit {lower!r} is above upper limit {upper!r}")
        if limit.get("velocity") is not None:
            velocity = _number(limit.get("velocity"), 0.0, where, "velocity limit")
            if not velocity > 0.0:
                raise ModelError(f"{where}: velocity limit must be > 0, got {velocity!r}")


def package_folder(folder: str | Path) -> Path:
    """``folder`` with symbolic links resolved, if it may be a package folder.

    A package folder (``robot.package_dirs`` of an experiment or of a run
    folder's ``metrics.json``, ``package_dirs=`` of :class:`~pinodual.DualArm`,
    ``extra_packages=`` here) widens the folders meshes may be read from, so
    after resolving symbolic links it must lie at least two folders below the
    filesystem root (``/opt/ros``, ``/home/me``; not ``/``, ``/usr``, ``/home``
    or ``/tmp``) and not in one of the :data:`SYSTEM_FOLDERS` (``/boot``,
    ``/dev``, ``/etc``, ``/proc``, ``/run``, ``/sys``).

    Raises:
        ModelError: One line naming the folder and the rule it breaks.

    """
    try:
        resolved = Path(folder).resolve()
    except (OSError, RuntimeError):  # a symbolic-link loop
        raise ModelError(f"package folder {folder} cannot be resolved (symbolic-link loop?)"
                         ) from None
    parts = resolved.parts
    named = f"package folder {folder}" + ("" if str(resolved) == str(folder)
                                          else f" (resolves to {resolved})")
    if len(parts) > 1 and parts[1] in SYSTEM_FOLDERS:
        raise ModelError(f"{named} is inside /{parts[1]}, a system folder; a package folder "
                         f"may not lie in {', '.join('/' + f for f in SYSTEM_FOLDERS)}")
    if len(parts) < 3:
        what = "the filesystem root" if len(parts) < 2 else "a top-level folder"
        raise ModelError(f"{named} is {what}; a package folder must lie at least two folders "
                         "below / (e.g. /opt/ros, /home/me)")
    return resolved


def given_package_dirs(package_dirs: Sequence[str | Path] | None) -> tuple[Path, ...]:
    """The folders given as ``package_dirs=`` (one path or a list), in their order.

    Raises:
        ArgumentTypeError: Not a path or a list or tuple of paths.
        OptionError: An empty path or one with a NUL character.
        ModelError: An entry is not a folder.

    """
    out = folders(package_dirs, "package_dirs")
    for folder in out:
        if not folder.is_dir():
            raise ModelError(f"package_dirs: {folder} is not a folder")
    return out


def check_mesh_extension(path: str | Path, where: str) -> None:
    """Refuse a mesh file without one of the :data:`MESH_EXTENSIONS` (any case).

    Raises:
        ModelError: ``where``, the file and the extensions allowed.

    """
    if Path(path).suffix.lower() not in MESH_EXTENSIONS:
        raise ModelError(f"{where}: {path} is not a mesh file (its extension must be one of "
                         f"{' '.join(MESH_EXTENSIONS)}, any case)")


def package_dirs() -> list[Path]:
    """Folders that ``package://NAME/...`` mesh URIs are looked up in (``DIR/NAME/...``).

    example-robot-data's ``share`` folder (its models use
    ``package://example-robot-data/robots/...``), then each entry of the
    ``ROS_PACKAGE_PATH`` environment variable, all with symbolic links resolved;
    an entry that :func:`package_folder` refuses (``/``, ``/etc/...``) is left out.
    """
    out: list[Path] = []
    try:
        share = Path(str(metadata.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share")))
        if (share / "example-robot-data").is_dir():
            out.append(share.resolve())
    except metadata.PackageNotFoundError:  # pragma: no cover - a declared dependency
        pass
    for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if entry and Path(entry).is_dir():
            try:
                out.append(package_folder(entry))
            except ModelError:
                continue
    return out


def _inside(path: Path, roots: Sequence[Path]) -> bool:
    return any(path == root or root in path.parents for root in roots)


def resolve_meshes(
    root: etree._Element,
    source: str,
    urdf_dir: str | Path | None,
    strict: bool = True,
    extra_packages: Sequence[str | Path] = (),
) -> dict[str, Path]:
    """Resolve every ``<mesh filename>`` of a parsed URDF and check where it points.

    A filename is ``package://NAME/PATH`` (looked up in :func:`package_dirs`),
    ``file:///ABSOLUTE`` or an absolute path, or a path relative to the URDF's
    folder ``urdf_dir``. Symbolic links and ``..`` are resolved first; the
    file must then lie inside ``urdf_dir`` or one of the package folders
    (each of ``extra_packages`` checked by :func:`package_folder`), and, with
    ``strict``, be a file with one of the :data:`MESH_EXTENSIONS`.

    Args:
        root: The ``<robot>`` element (see :func:`parse_urdf`).
        source: The URDF's name in messages.
        urdf_dir: The folder the URDF was read from, or ``None`` when unknown.
        strict: Also refuse meshes that cannot be found, relative paths when
            ``urdf_dir`` is ``None`` and URI schemes other than ``package``
            and ``file`` (what opening the meshes needs). With ``False`` only
            files that resolve outside the allowed folders are refused.
        extra_packages: More package folders, searched before :func:`package_dirs`.

    Returns:
        Each filename as written mapped to the resolved file (only those
        that could be resolved when ``strict`` is false).

    Raises:
        ModelError: A package folder is refused, a mesh is outside the
            allowed folders (or, with ``strict``, missing, not resolvable or
            without a mesh extension).

    """
    _require_root(root)
    packages = [package_folder(p) for p in folders(extra_packages, "extra_packages")] \
        + package_dirs()
    base = file_path(urdf_dir, "urdf_dir", exc=ModelError).resolve() \
        if urdf_dir is not None else None
    roots = ([base] if base is not None else []) + packages
    shown = ", ".join(str(r) for r in roots) or "none"
    out: dict[str, Path] = {}
    for element in root.iter("mesh"):
        name = element.get("filename")
        if name is None:
            continue
        where = f"{source}: mesh '{name}'"
        candidate: Path | None = None
        if name.startswith("package://"):
            rest = name[len("package://"):]
            for folder in packages:
                if (folder / rest).exists():
                    candidate = folder / rest
                    break
            if candidate is None:
                if strict:
                    raise ModelError(f"{where} is not in any package folder ({shown})")
                continue
        else:
            path = name[len("file://"):] if name.startswith("file://") else name
            if re.match(r"^[A-Za-z][A-Za-z0-9+.-]*://", path):
                if strict:
                    raise ModelError(f"{where}: only package:// and file:// URIs are supported")
                continue
            if os.path.isabs(path):
                candidate = Path(path)
            elif base is not None:
                candidate = base / path
            elif os.path.normpath(path).split(os.sep)[0] == os.pardir:
                raise ModelError(f"{where} climbs out of the URDF's folder; "
                                 f"meshes must be inside {shown}")
            elif strict:
                raise ModelError(f"{where} is relative but the URDF's folder is not known")
            else:
                continue
        try:
            resolved = candidate.resolve()
        except (OSError, RuntimeError):  # a symbolic-link loop
            raise ModelError(f"{where} cannot be resolved (symbolic-link loop?)") from None
        if not _inside(resolved, roots):
            raise ModelError(f"{where} resolves to {resolved}, outside the allowed folders "
                             f"({shown})")
        if strict and not resolved.is_file():
            raise ModelError(f"{where}: no such file {resolved}")
        if strict:
            check_mesh_extension(resolved, where)
        out[name] = resolved
    return out



def urdf_with_checked_meshes(
    text: str | bytes, source: str, urdf_path: str | Path | None,
    extra_packages: Sequence[str | Path] = (),
) -> tuple[str, dict[str, Path]]:
    """URDF text whose mesh filenames are the files :func:`resolve_meshes` checked.

    Every mesh must resolve inside the URDF's folder or a package folder
    (``strict``); its ``filename`` is replaced by the resolved file, so Pinocchio
    (and assimp) open exactly those. Returns the XML text and the mapping from
    each filename as written to its file.

    Raises:
        ModelError: The text is not a URDF, or a mesh is missing or outside
            those folders (one line naming it).

    """
    root = parse_urdf(text, source, allow_mimic=True)  # the model has locked them already
    folder = file_path(urdf_path, "urdf_path", exc=ModelError).parent \
        if urdf_path is not None else None
    meshes = resolve_meshes(root, source, folder, strict=True, extra_packages=extra_packages)
    if not meshes:
        return decode_urdf(text, source), meshes
    for element in root.iter("mesh"):
        name = element.get("filename")
        if name is not None:
            element.set("filename", str(meshes[name]))
    return etree.tostring(root, encoding="unicode"), meshes


def load_model_from_string(
    text: str | bytes,
    source: str = "<string>",
    urdf_dir: str | Path | None = None,
    *,
    allow_mimic: bool = False,
    extra_packages: Sequence[str | Path] = (),
) -> pin.Model:
    """Build a fixed-base Pinocchio model from URDF text.

    Args:
        text: The URDF (bytes in any encoding :func:`decode_urdf` reads, or text).
        source: Its name in error messages.
        urdf_dir: The folder it was read from; mesh paths are checked against
            it (see :func:`resolve_meshes`, not strict: missing meshes are
            only refused when the visual geometry is built).
        allow_mimic: Accept ``<mimic>`` joints; Pinocchio then builds them as
            independent joints (``DualArm`` locks them, see
            :func:`mimic_joints`). Refused by default.
        extra_packages: More folders for ``package://`` meshes.

    Raises:
        ModelError: The text is too large, undecodable, declares a DOCTYPE or
            entities, is not well-formed XML, has no ``<robot>`` root, fails a
            joint check, points at a mesh outside the allowed folders, or
            Pinocchio rejects it.

    """
    xml, root = _screen(text, source, allow_mimic)
    resolve_meshes(root, source, urdf_dir, strict=False, extra_packages=extra_packages)
    return parse_quietly(lambda: pin.buildModelFromXML(xml), source)


def load_urdf_file(
    path: str | Path, *, allow_mimic: bool = False, extra_packages: Sequence[str | Path] = ()
) -> tuple[pin.Model, bytes]:
    """Read a URDF file and build its fixed-base Pinocchio model; returns (model, text).

    Meshes are checked against the file's folder (see :func:`load_model_from_string`).

    Raises:
        ArgumentTypeError: ``path`` is not a str or path-like object.
        ModelError: The file is missing, unreadable, or not a valid URDF.

    """
    file_path(path, "path", exc=ModelError)
    try:
        raw = read_input_file(path, MAX_URDF_BYTES)
    except OSError as exc:
        raise ModelError(f"{path}: {exc.strerror}") from None
    model = load_model_from_string(raw, source=str(path), urdf_dir=Path(path).parent,
                                   allow_mimic=allow_mimic, extra_packages=extra_packages)
    return model, raw


def frame_id(model: pin.Model, name: str) -> int:
    """Index of frame ``name``.

    Raises:
        ArgumentTypeError: ``model`` is not a ``pinocchio.Model`` or ``name`` not a str.
        FrameNotFound: No such frame; the error lists the frames the model has.

    """
    if not isinstance(model, pin.Model):
        raise ArgumentTypeError(f"model must be a pinocchio.Model, got {type(model).__name__}")
    if not isinstance(name, str):
        raise ArgumentTypeError(f"frame name must be a str, got {type(name).__name__}")
    if not model.existFrame(name):
        raise FrameNotFound(name, [f.name for f in model.frames])
    return int(model.getFrameId(name))
