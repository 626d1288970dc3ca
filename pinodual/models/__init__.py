"""Robot models: DH tables, DH-to-URDF generation, safe URDF loading, the dual-arm model.

The names a model builder uses, loaded on first use (nothing is imported with
the package):

- :class:`DualArm` (also at the root), :data:`FRAMES`, :data:`BAXTER_B_OFFSET`
  (:mod:`pinodual.models.dual_arm`);
- :class:`DHTable`, :class:`DHJoint`, :class:`ModifiedDHJoint`, :class:`Flange`,
  :func:`baxter_table`, :func:`panda_table` (:mod:`pinodual.models.dh`);
- :func:`dual_arm_urdf`, :func:`single_arm_urdf`, :func:`multi_arm_urdf`
  (:mod:`pinodual.models.urdf`);
- the preset robots: :mod:`pinodual.models.presets` (``presets()``, ``preset(name)``,
  ``robot_file``); URDF loading: :mod:`pinodual.models.loading`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pinodual._lazy import lazy_namespace

_EXPORTS = {
    "BAXTER_B_OFFSET": "pinodual.models.dual_arm",
    "DualArm": "pinodual.models.dual_arm",
    "FRAMES": "pinodual.models.dual_arm",
    "DHJoint": "pinodual.models.dh",
    "DHTable": "pinodual.models.dh",
    "Flange": "pinodual.models.dh",
    "ModifiedDHJoint": "pinodual.models.dh",
    "baxter_table": "pinodual.models.dh",
    "panda_table": "pinodual.models.dh",
    "dual_arm_urdf": "pinodual.models.urdf",
    "multi_arm_urdf": "pinodual.models.urdf",
    "single_arm_urdf": "pinodual.models.urdf",
}

__all__ = [
    "BAXTER_B_OFFSET",
    "FRAMES",
    "DHJoint",
    "DHTable",
    "DualArm",
    "Flange",
    "ModifiedDHJoint",
    "baxter_table",
    "dual_arm_urdf",
    "multi_arm_urdf",
    "panda_table",
    "single_arm_urdf",
]


__getattr__, __dir__ = lazy_namespace(__name__, _EXPORTS)


if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from pinodual.models.dh import (
        DHJoint,
        DHTable,
        Flange,
        ModifiedDHJoint,
        baxter_table,
        panda_table,
    )
    from pinodual.models.dual_arm import BAXTER_B_OFFSET, FRAMES, DualArm
    from pinodual.models.urdf import dual_arm_urdf, multi_arm_urdf, single_arm_urdf
