"""Any preset robot, three levels: relative pose, one hand's pose, posture; an HTML animation.

Level 1 keeps arm B's hand {3} at its start pose relative to arm A's hand {2} while the pair
moves; level 2 lifts arm A's hand {2} by 5 cm in its base {1}; level 3 stays near the start
posture with the redundancy left.

Run:  python examples/preset_stack.py [PRESET] [--duration SECONDS] [--out FILE.html]
      (PRESET: one of `pinodual presets`, default panda-pair)
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin

import pinodual as pd


def main(preset: str = "panda-pair", duration: float = 4.0,
         out: str | None = "preset_stack.html") -> pd.Result:
    arm = pd.DualArm.preset(preset)
    q0 = arm.q0
    T23 = arm.relative_placement(q0)
    T12 = arm.hand_a_placement(q0)  # {2} in {1}: arm A's hand in its base
    lift = pin.SE3(T12.rotation, T12.translation + np.array([0.0, 0.0, 0.05]))
    stack = pd.TaskStack([
        pd.RelativePoseTask(arm, T23, pd.FixedGain(2.0)),
        pd.FramePoseTask(arm, lift, pd.FixedGain(2.0)),
        pd.PostureTask(arm, q0, pd.FixedGain(0.5)),
    ], projection="siciliano", damping=1e-3,
        # qdot scaled down as a whole to the joint speed limits (JointVelocityLimits(arm)
        # alone would hold them as hard constraints above the levels)
        constraints=[pd.JointVelocityLimits(arm, method="scale-all")])
    result = pd.simulate(stack, duration=duration, dt=0.01)
    for name, e in result.errors.items():
        print(f"{preset:10s} {name:8s} final |error| = {np.linalg.norm(e[-1]):.2e}")
    if out is not None:
        pd.viz.record(arm, result.t, result.q, out)
        print(f"wrote {out}")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("preset", nargs="?", default="panda-pair", help="a preset robot")
    parser.add_argument("--duration", type=float, default=4.0, help="simulated time [s]")
    parser.add_argument("--out", default="preset_stack.html", help="animation file")
    args = parser.parse_args()
    main(args.preset, args.duration, args.out)
