"""The preset robots' recipes: what ``DualArm.preset(name)`` builds.

The public face is :mod:`pinodual.models.presets` (``preset(name)``,
``presets()``, and the names below). Each recipe builds its robot from the
class it is given (:class:`~pinodual.models.dual_arm.DualArm`), so that this
module never imports :mod:`pinodual.models.dual_arm`, which imports it for
:meth:`DualArm.preset`: the two do not import each other.

The presets, their frames and start configurations: :mod:`pinodual.models.presets`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from pinodual.exceptions import ModelError, OptionError
from pinodual.models.loading import package_dirs

if TYPE_CHECKING:
    from pinodual.models.dual_arm import DualArm

__all__ = [
    "BAXTER_Q0_LEFT",
    "BAXTER_Q0_RIGHT",
    "PANDA_Q0",
    "PRESETS",
    "UR5_Q0_A",
    "UR5_Q0_B",
    "Preset",
    "lookup",
    "robot_file",
]

BAXTER_Q0_LEFT = (-0.5, -0.5, 0.0, 1.6, 0.0, 0.9, 0.0)
"""Real Baxter's left arm at q0: s0, s1, e0, e1, w0, w1, w2 [rad] (elbow e1 and wrist
w1 bent, so neither the stretched elbow nor the aligned wrist is near)."""

BAXTER_Q0_RIGHT = (0.5, -0.5, 0.0, 1.6, 0.0, 0.9, 0.0)
"""Real Baxter's right arm at q0 [rad]: the left arm's mirror image (s0, e0, w0, w2 negated)."""

PANDA_Q0 = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)
"""Each Panda at q0: Franka's "ready" configuration, joints 1..7 [rad]."""

UR5_Q0_A = (-0.4, -1.2, 1.6, -1.97, -1.57, 0.0)
"""UR5 A at q0: shoulder pan, shoulder lift, elbow, wrist 1, 2, 3 [rad] (elbow bent,
wrist 2 away from 0 and pi, wrist centre off the shoulder axis)."""

UR5_Q0_B = (0.4, -1.2, 1.6, -1.97, -1.57, 0.0)
"""UR5 B at q0 [rad]: as A, shoulder pan turned the other way (towards A)."""


@dataclass(frozen=True)
class Preset:
    """One ready-made robot.

    Attributes:
        name: Its name for :func:`preset`.
        description: One line for listings.
        build: Builds the robot (a new one at every call) from the class it is
            given, :class:`~pinodual.models.dual_arm.DualArm` or a subclass.

    """

    name: str
    description: str
    build: Callable[[type[DualArm]], DualArm]


def robot_file(relative: str) -> Path:
    """A file of example-robot-data's ``robots`` folder (``"panda_description/urdf/panda.urdf"``).

    Raises:
        ModelError: No package folder holds it.

    """
    folders = package_dirs()
    for folder in folders:
        candidate = folder / "example-robot-data" / "robots" / relative
        if candidate.is_file():
            return candidate
    shown = ", ".join(str(f) for f in folders) or "none"
    raise ModelError(f"example-robot-data's {relative} is in no package folder ({shown}); "
                     "install example-robot-data or add its share folder to ROS_PACKAGE_PATH")


def _baxter_dh(cls: type[DualArm]) -> DualArm:
    return cls.baxter()  # the paper's set-up: B's base at (0, -0.5, 0) m


def _baxter(cls: type[DualArm]) -> DualArm:
    return cls.from_urdf(
        robot_file("baxter_description/urdf/baxter.urdf"),
        a_joints="left_", b_joints="right_",
        a_base="left_arm_mount", a_ee="left_gripper",
        b_ee="right_gripper", b_base="right_arm_mount",
        q0=[*BAXTER_Q0_LEFT, *BAXTER_Q0_RIGHT],
    )


def _panda_pair(cls: type[DualArm]) -> DualArm:
    return cls.from_arms(
        robot_file("panda_description/urdf/panda.urdf"),
        base_a=pin.SE3(np.eye(3), np.array([-0.5, 0.0, 0.0])),
        base_b=pin.SE3(pin.utils.rotate("z", math.pi), np.array([0.5, 0.0, 0.0])),
        ee="panda_hand_tcp", base="panda_link0",
        q0=[*PANDA_Q0, *PANDA_Q0],
    )


def _ur5_pair(cls: type[DualArm]) -> DualArm:
    return cls.from_arms(
        robot_file("ur_description/urdf/ur5_robot.urdf"),
        base_a=pin.SE3(np.eye(3), np.array([0.0, 0.4, 0.0])),
        base_b=pin.SE3(np.eye(3), np.array([0.0, -0.4, 0.0])),
        ee="tool0", base="base_link",
        q0=[*UR5_Q0_A, *UR5_Q0_B],
    )


PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset("baxter-dh", "the paper's set-up: two Table 1 DH Baxter arms, "
               "B's base 0.5 m from A's along -y", _baxter_dh),
        Preset("baxter", "real Baxter (example-robot-data): left arm A, right arm B, "
               "head and grippers locked", _baxter),
        Preset("panda-pair", "two Franka Pandas 1 m apart along x, facing each other, "
               "fingers locked", _panda_pair),
        Preset("ur5-pair", "two UR5s side by side 0.8 m apart along y, both facing +x",
               _ur5_pair),
    )
}
"""Every preset by name, in listing order."""


def lookup(name: str) -> Preset:
    """The recipe of the preset ``name``.

    Raises:
        OptionError: Unknown name; the message lists the presets.

    """
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise OptionError(f"unknown preset {name!r}; presets are: "
                          f"{', '.join(PRESETS)}") from None
