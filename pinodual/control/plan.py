"""The layout of the compiled step's plan, declared once.

A :class:`~pinodual.TaskStack` describes its step to the compiled kernel
(:func:`pinodual.control._kernels.stack_step`) as one int64 array, the *plan*::

    [ header (HEADER ints) | level offsets (levels + 1) | items (ITEM_INTS per task) | joints ]

and keeps every float of the step in one float64 *workspace* ``W`` (its error,
Jacobian, feed-forward, right-hand side, command and qdot buffers are views of
it). This module is the one place that says what each slot holds:

- :class:`Header`: the sizes, where the parts of the plan and the regions of the
  workspace start, the error report of a failed gain, and the addresses of the
  state a plan steps in one call (:func:`~pinodual.control._kernels.planned_step`);
- :class:`Item`: one row per task: which kernel computes its terms and its gain,
  and what they read (frame indices, addresses of targets, gains and states, or
  of a user's compiled function and its parameters);
- :class:`Workspace`: the regions of ``W``;
- :data:`TASK`, :data:`GAIN`, :data:`STEP`, :data:`PHASE`: the kinds of terms and
  gains, the step's result codes and what one call of it does.

Each layout is a :class:`~typing.NamedTuple` whose field order is the layout;
:data:`HDR`, :data:`IT` are its instances holding each field's index, which the
compiled code reads as constants (``plan[HDR.levels]``) and the Python code writes
by name (:class:`PlanWriter`). Addresses are ints of ``ndarray.ctypes.data``: the
stack holds a reference to every array whose address a plan holds for as long as
the plan exists.

numba freezes these constants into the compiled code and checks its cache against
the kernel's own file only: after editing this file, delete the ``__pycache__``
folders under ``pinodual/control``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FRAME_SCRATCH",
    "GAIN",
    "HDR",
    "HEADER",
    "IT",
    "ITEM_INTS",
    "PHASE",
    "STEP",
    "TASK",
    "GainKinds",
    "Header",
    "Item",
    "Phases",
    "PlanWriter",
    "StepCodes",
    "TaskKinds",
    "Workspace",
    "read_header",
    "workspace",
]


class Header(NamedTuple):
    """The plan's header, slot by slot (a field's index in this tuple is its slot)."""

    items: int = 0
    """Number of tasks (items)."""
    levels: int = 0
    """Number of priority levels L."""
    nv: int = 0
    """Velocity coordinates of the model."""
    m: int = 0
    """Rows of all levels together."""
    offsets: int = 0
    """Where the L + 1 level offsets (row indices, 0 ... m) start in the plan."""
    item0: int = 0
    """Where the items start in the plan."""
    wsize: int = 0
    """Length of the workspace W."""
    e: int = 0
    """Start in W of the errors (m)."""
    J: int = 0
    """Start in W of the Jacobian rows (m x nv, row-major)."""
    xd: int = 0
    """Start in W of the feed-forward velocities (m)."""
    r: int = 0
    """Start in W of the right-hand sides xd + u (m), scaled like J in weighted levels."""
    u: int = 0
    """Start in W of the commands (m)."""
    qdot: int = 0
    """Start in W of the solution (nv)."""
    Qa: int = 0
    """Start in W of the solver's row basis of the levels above (nv x nv)."""
    sw: int = 0
    """Start in W of the per-item sqrt(weight) (0: unweighted level)."""
    eye: int = 0
    """Start in W of a 4 x 4 identity (the world as a reference frame)."""
    fscr: int = 0
    """Start in W of the frame kernels' scratch (FRAME_SCRATCH + 3 nv)."""
    sscr: int = 0
    """Start in W of the solver's scratch."""
    ssize: int = 0
    """Length of the solver's scratch."""
    err_item: int = 0
    """Written by the kernel: the item whose gain failed (STEP.gain_failed) or whose
    compiled terms did (STEP.terms_failed)."""
    err_comp: int = 0
    """Written by the kernel: the component the failed gain could not compute."""
    s_ready: int = 0
    """1 when the slots below describe a state (planned_step), else 0."""
    s_q: int = 0
    """Address of the state's q (nq floats)."""
    s_nq: int = 0
    """nq."""
    s_jwt: int = 0
    """Address of data.J transposed (nv x 6)."""
    s_omi: int = 0
    """Address of the joint placements (nj x 12)."""
    s_nj: int = 0
    """nj, Pinocchio's joint count."""
    s_meta: int = 0
    """Address of the frame meta (k x (2 + nv), int64)."""
    s_k: int = 0
    """k, the state's frame count."""
    s_placement: int = 0
    """Address of the frame placements in their joints (k x 12)."""
    s_h: int = 0
    """Address of the frame placements H (k x 4 x 4)."""
    s_j: int = 0
    """Address of the frame Jacobians J (k x 6 x nv)."""
    s_w: int = 0
    """Address of the workspace W."""
    s_siciliano: int = 0
    """1: the Siciliano-Slotine projection, 0: the paper's."""
    s_cond: int = 0
    """Index in W of the solver's condition limit (negative: the caller solves)."""


class Item(NamedTuple):
    """One task's row of the plan, slot by slot (a field's index is its slot)."""

    task: int = 0
    """How its terms are computed: a :data:`TASK` kind."""
    row: int = 0
    """Its first row in the stacked levels."""
    dim: int = 0
    """Its rows."""
    weighted: int = 0
    """1: scale its rows by sw[item] (a level of several tasks)."""
    frame: int = -1
    """Frame tasks: index of the moving frame f in the state."""
    reference: int = -1
    """Frame tasks: index of the reference frame r, -1 for the world."""
    reference_moves: int = 0
    """Frame tasks: 1 when r moves (its Jacobian is used)."""
    r0: int = 0
    """Frame tasks: first row of [translation; rotation] kept."""
    r1: int = 0
    """Frame tasks: one past the last row kept."""
    target: int = 0
    """Frame tasks: address of T*_rf (4 x 4); joint tasks: of the target angles (dim)."""
    velocity: int = 0
    """Frame tasks: address of the target twist (6)."""
    joints: int = 0
    """Joint tasks: where the dim joint (velocity) indices start in the plan."""
    function: int = 0
    """Compiled user terms: address of the C-callable function (pinodual.control.compiled)."""
    frames: int = 0
    """Compiled user terms: address of the task's frame indices in the state (int64)."""
    n_frames: int = 0
    """Compiled user terms: how many frames."""
    params: int = 0
    """Compiled user terms: address of the task's float64 parameters, read in place."""
    n_params: int = 0
    """Compiled user terms: how many parameters."""
    gain: int = 0
    """How its command is computed: a :data:`GAIN` kind."""
    gain_state: int = 0
    """Address of the gain's array: K (dim) for fixed gains, the packed state (dim x 7)
    for NI-PID, the provider's state for a compiled user gain."""
    gain_params: int = 0
    """NI-PID: address of its parameters (NIPID_PARAMS)."""
    gain_function: int = 0
    """Compiled user gain: address of the C-callable function."""
    gain_size: int = 0
    """Compiled user gain: length of its state."""


class TaskKinds(NamedTuple):
    """Values of :attr:`Item.task`."""

    external: int = 0
    """Written by the caller before the compiled call (``Task.terms_into``)."""
    frame: int = 1
    """A frame pose task with the paper's error (``frame_terms``)."""
    joint: int = 2
    """Joint angles towards targets, the selection Jacobian."""
    compiled: int = 3
    """A user's compiled terms function (``pinodual.control.compiled.compiled_terms``)."""


class GainKinds(NamedTuple):
    """Values of :attr:`Item.gain`."""

    external: int = 0
    """Applied by the caller before the compiled call (``GainProvider.command_into``)."""
    fixed: int = 1
    """u = K e, one gain per component."""
    nipid: int = 2
    """Eqs. (5)-(8) on the provider's packed state."""
    compiled: int = 3
    """A user's compiled gain function (``pinodual.control.compiled.compiled_gain``)."""


class StepCodes(NamedTuple):
    """Negative results of the compiled step (a non-negative one counts the levels solved)."""

    bad_plan: int = -1
    """An array does not fit the plan (nothing done)."""
    gain_failed: int = -2
    """A gain could not compute a component (Header.err_item, Header.err_comp say which)."""
    bad_q: int = -3
    """q has the wrong length or is not finite (nothing changed)."""
    terms_failed: int = -4
    """A user's compiled terms function returned False (Header.err_item says which)."""


class Phases(NamedTuple):
    """What one call of the compiled step does (its ``phase`` argument)."""

    all: int = 0
    """Terms, gains, weights and the solution."""
    terms: int = 1
    """The terms of the compiled tasks only (the caller then runs the tasks and gains
    outside the compiled step)."""
    rest: int = 2
    """The gains, weights and the solution, the terms being in place."""


HDR = Header(*range(len(Header._fields)))
"""Each header field's slot."""
HEADER = len(Header._fields)
"""Length of the header."""
IT = Item(*range(len(Item._fields)))
"""Each item field's slot, relative to the item's start."""
ITEM_INTS = len(Item._fields)
"""Length of one item."""
TASK = TaskKinds()
GAIN = GainKinds()
STEP = StepCodes()
PHASE = Phases()
FRAME_SCRATCH = 16 + 27
"""The frame kernels' scratch is FRAME_SCRATCH + 3 nv floats (a 4 x 4 pose first)."""


class Workspace(NamedTuple):
    """Regions of the float64 workspace W, in order: (start, length) of each."""

    e: tuple[int, int]
    J: tuple[int, int]
    xd: tuple[int, int]
    r: tuple[int, int]
    u: tuple[int, int]
    qdot: tuple[int, int]
    Qa: tuple[int, int]
    sw: tuple[int, int]
    eye: tuple[int, int]
    fscr: tuple[int, int]
    cond: tuple[int, int]
    sscr: tuple[int, int]

    @property
    def size(self) -> int:
        """Length of W."""
        start, length = self[-1]
        return start + length

    def view(self, W: NDArray[np.float64], name: str) -> NDArray[np.float64]:
        """Region ``name`` of ``W`` (1-D)."""
        start, length = getattr(self, name)
        return W[start:start + length]


def workspace(m: int, nv: int, items: int, solve_scratch: int) -> Workspace:
    """The regions of W for m rows, nv joints, ``items`` tasks and the solver's scratch."""
    sizes = (m, m * nv, m, m, m, nv, nv * nv, items, 16, FRAME_SCRATCH + 3 * nv, 1,
             solve_scratch)
    regions = []
    start = 0
    for n in sizes:
        regions.append((start, n))
        start += n
    return Workspace(*regions)


def read_header(plan: NDArray[np.int64]) -> Header:
    """The header of ``plan``, by name."""
    return Header(*(int(v) for v in plan[:HEADER]))


class PlanWriter:
    """Assembles a plan: a :class:`Header`, the level offsets, one :class:`Item` per task.

    Joint indices are appended with :meth:`add_joints`, which returns where they start.
    """

    def __init__(self, offsets: NDArray[np.int64], items: int) -> None:
        self.offsets = np.asarray(offsets, dtype=np.int64)
        self.item0 = HEADER + self.offsets.shape[0]
        self.extra0 = self.item0 + items * ITEM_INTS
        self.items: list[Item] = []
        self.extra: list[int] = []

    def add_joints(self, indices: Iterable[int] | NDArray[np.int64]) -> int:
        """Append joint indices; returns their start in the plan."""
        start = self.extra0 + len(self.extra)
        self.extra += [int(j) for j in indices]
        return start

    def array(self, header: Header) -> NDArray[np.int64]:
        """The plan: ``header`` (its offsets and item0 filled in), offsets, items, joints."""
        header = header._replace(offsets=HEADER, item0=self.item0)
        parts = [np.array(header, dtype=np.int64), self.offsets,
                 np.array([v for item in self.items for v in item], dtype=np.int64),
                 np.array(self.extra, dtype=np.int64)]
        return np.concatenate(parts).astype(np.int64)
