"""The paper's two tasks as a placo problem, for the benchmarks (step.py, constrained.py).

Same URDF text as the pinodual arm (written to a file by the caller), same joint
order, floating base masked; the relative pose of {3} in {2} is a hard task, the
pose of {2} in the world a soft one, regularisation 1e-6.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pinocchio as pin

import pinodual as pd


def placo_problem(placo: Any, urdf_path: Path, arm: pd.DualArm, T23: pin.SE3, T12: pin.SE3,
                  dt: float, limits: bool) -> tuple[Any, Any, Any, Any, list[str]]:
    """(robot, solver, relative task, hand task, joint names), the robot at ``arm.q0``.

    ``T23``: target of {3} in {2}; ``T12``: target of {2} in {1} [m, rad];
    ``limits``: placo's joint position and velocity limits on or off; ``dt`` [s].
    """
    names = [str(n) for n in arm.model.names[1:]]
    T_w1 = arm.state(arm.q0, [arm.frames[1]]).placement(arm.frames[1])
    robot = placo.RobotWrapper(str(urdf_path), placo.Flags.ignore_collisions)
    for name, value in zip(names, arm.q0, strict=True):
        robot.set_joint(name, float(value))
    robot.update_kinematics()
    solver = placo.KinematicsSolver(robot)
    solver.mask_fbase(True)
    solver.enable_joint_limits(limits)
    solver.enable_velocity_limits(limits)
    solver.dt = dt
    rel = solver.add_relative_frame_task(arm.frames[2], arm.frames[3], T23.homogeneous)
    rel.configure("relative", "hard", 1.0, 1.0)
    hand = solver.add_frame_task(arm.frames[2], (T_w1 * T12).homogeneous)
    hand.configure("hand", "soft", 1.0, 1.0)
    solver.add_regularization_task(1e-6)
    return robot, solver, rel, hand, names
