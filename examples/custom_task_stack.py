"""A three-level stack through the public API: relative pose, arm-A pose (NI-PID), posture.

Run:  python examples/custom_task_stack.py [--duration SECONDS]
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin

import pinodual as pd


def main(duration: float = 5.0) -> pd.Result:
    arm = pd.DualArm.baxter()  # the paper's set-up: arm B's base at (0, -0.5, 0) m
    q0 = arm.q0

    # Level 1: keep arm B's end effector 0.5 m beside arm A's and 0.1 m further along {2}'s z.
    T23 = arm.relative_placement(q0)
    relative = pd.RelativePoseTask(
        arm, pin.SE3(T23.rotation, np.array([0.0, -0.5, 0.1])), pd.FixedGain(2.0)
    )

    # Level 2: move arm A's end effector up and back, gains adapted online by NI-PID.
    T12 = arm.hand_a_placement(q0)  # {2} in {1}: arm A's hand in its base
    hand = pd.FramePoseTask(
        arm,
        pin.SE3(T12.rotation, T12.translation + np.array([-0.1, 0.0, 0.15])),
        pd.NIPID(dim=6, gain=0.02, eta_i=0.05, eta_p=0.05, eta_d=0.05, seed=1),
    )

    # Level 3: with the redundancy left, stay near the start posture.
    posture = pd.PostureTask(arm, q0, pd.FixedGain(0.5))

    stack = pd.TaskStack([relative, hand, posture], projection="siciliano")
    result = pd.simulate(stack, duration=duration, dt=0.01)  # from arm.q0
    for name, e in result.errors.items():
        print(f"{name:8s} final |error| = {np.linalg.norm(e[-1]):.2e}")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
    main(parser.parse_args().duration)
