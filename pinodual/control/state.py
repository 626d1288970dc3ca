"""Moved: :class:`KinematicState` lives in :mod:`pinodual.kinematics.state`.

This module keeps the old import path working (``from pinodual.control.state
import KinematicState``); new code imports from :mod:`pinodual.kinematics.state`.
"""

from __future__ import annotations

from pinodual.kinematics.state import KinematicState

__all__ = ["KinematicState"]
