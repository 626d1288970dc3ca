"""Ready-made dual-arm robots: ``DualArm.preset(name)``, and the list of them.

=============  ===============================================================
name           what
=============  ===============================================================
``baxter-dh``  the paper's set-up: two Table 1 DH arms, B's base 0.5 m from A's
               along -y (``DualArm.baxter()``)
``baxter``     the real Baxter (example-robot-data): left arm A, right arm B
``panda-pair`` two Franka Pandas 1 m apart along x, facing each other
``ur5-pair``   two UR5s side by side, 0.8 m apart along y, both facing +x
=============  ===============================================================

The real robots come from example-robot-data's URDFs (found with
:func:`pinodual.models.loading.package_dirs`), with their joint position and
velocity limits. Every preset has a start configuration ``q0`` inside the
joint limits and away from singularities; docs/robots.md gives the smallest
singular values of J_R, J_A and J_B at ``q0`` (checked by
``tests/test_byo_robot.py``).

Frames {1}..{4} (A base, A end effector, B end effector, B base):

- ``baxter-dh``: ``a_base``, ``a_ee``, ``b_ee``, ``b_base``;
- ``baxter``: ``left_arm_mount``, ``left_gripper``, ``right_gripper``, ``right_arm_mount``;
- ``panda-pair``: ``a_panda_link0``, ``a_panda_hand_tcp``, ``b_panda_hand_tcp``,
  ``b_panda_link0``;
- ``ur5-pair``: ``a_base_link``, ``a_tool0``, ``b_tool0``, ``b_base_link``.

The recipes live in :mod:`pinodual.models.catalogue`, below
:mod:`pinodual.models.dual_arm`; this module, above both, is where to find them.
"""

from __future__ import annotations

from pinodual.models.catalogue import (
    BAXTER_Q0_LEFT,
    BAXTER_Q0_RIGHT,
    PANDA_Q0,
    PRESETS,
    UR5_Q0_A,
    UR5_Q0_B,
    Preset,
    robot_file,
)
from pinodual.models.dual_arm import DualArm

__all__ = [
    "BAXTER_Q0_LEFT",
    "BAXTER_Q0_RIGHT",
    "PANDA_Q0",
    "PRESETS",
    "UR5_Q0_A",
    "UR5_Q0_B",
    "Preset",
    "preset",
    "presets",
    "robot_file",
]


def presets() -> list[tuple[str, str]]:
    """``[(name, one-line description)]`` of every preset, in listing order."""
    return [(p.name, p.description) for p in PRESETS.values()]


def preset(name: str) -> DualArm:
    """Build the preset ``name`` (see the module docstring): ``DualArm.preset(name)``.

    Raises:
        OptionError: Unknown name; the message lists the presets.
        ModelError: The robot's URDF is not installed.

    """
    return DualArm.preset(name)
