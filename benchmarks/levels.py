"""Time per control step against the number of priority levels, fixed and NI-PID gains.

Uses only API that every pinodual version has had (``RelativePoseTask``,
``FramePoseTask``, ``PostureTask``, ``TaskStack.velocity``, ``pin.integrate``), so
the same script compares two checkouts on one machine:

    PYTHONPATH=/path/to/other/checkout python benchmarks/levels.py

Levels: 1 = relative pose; 2 = + arm-A pose; 3 = + arm-A position; 4 = + posture.
``moving1`` is level 1 tracking a sinusoid, so that q changes at every step (a converged
constant target stops q, which a q-keyed cache would turn into skipped kinematics).
Each number is the minimum over 7 repeats of 3000 steps [us], after 300 warm-up steps.
"""

from __future__ import annotations

import timeit

import numpy as np
import pinocchio as pin

import pinodual as pd

REPEATS, STEPS, WARMUP, DT = 7, 3000, 300, 0.01


def make_step(arm, gains, levels, moving=False):
    T23, T12 = arm.relative_placement(arm.q0), arm.hand_a_placement(arm.q0)
    t1 = pin.SE3(T23.rotation, np.array([0.0, -0.5, 0.2]))
    if moving:
        t1 = pd.SinusoidalPose(t1, (0.0, 0.1, 0.0), 0.3)
    t2 = pin.SE3(T12.rotation, np.array([0.7, 0.0, 0.5]))
    if gains == "fixed":
        g1, g2 = pd.FixedGain(2.0), pd.FixedGain(3.0)
    else:
        g1 = pd.NIPID(6, 5.0, 1.0, 1.0, 1.0, seed=0, inputs="time-scaled", u_max=0.5)
        g2 = pd.NIPID(6, 5.0, 1.0, 1.0, 1.0, seed=1, inputs="time-scaled", u_max=0.5)
    tasks = [pd.RelativePoseTask(arm, t1, g1), pd.FramePoseTask(arm, t2, g2),
             pd.FramePoseTask(arm, t2, pd.FixedGain(3.0), mode="position", name="p"),
             pd.PostureTask(arm, arm.q0, pd.FixedGain(0.5))][:levels]
    stack = pd.TaskStack(tasks)
    state = {"q": arm.q0.copy(), "t": 0.0}

    def step():
        qdot = stack.velocity(state["q"], state["t"], DT)
        state["q"] = pin.integrate(arm.model, state["q"], qdot * DT)
        state["t"] += DT

    return step


def main() -> None:
    arm = pd.DualArm.baxter(offset=(0.0, -0.5, 0.0))
    cases = [("fixed", 1, False), ("moving", 1, True), ("fixed", 2, False),
             ("nipid", 2, False), ("fixed", 3, False), ("fixed", 4, False)]
    out = []
    for name, levels, moving in cases:
        step = make_step(arm, "nipid" if name == "nipid" else "fixed", levels, moving)
        for _ in range(WARMUP):
            step()
        best = min(timeit.repeat(step, number=STEPS, repeat=REPEATS)) / STEPS * 1e6
        out.append(f"{name}{levels}={best:.2f}")
    print(" ".join(out))


if __name__ == "__main__":
    main()
