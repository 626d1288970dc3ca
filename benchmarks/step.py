"""Cost of one control step, side by side: Pinocchio's floor, pinodual, pink (and placo).

One process, one machine. Each variant runs >= 2000 steps after a warm-up,
repeated >= 5 times; the table gives the median time per step [us].

- pinocchio_floor_us: computeJointJacobians + updateFramePlacements + two
  getFrameJacobian(LOCAL_WORLD_ALIGNED), nothing else.
- pinodual_fixed_us / pinodual_nipid_us: TaskStack.velocity + pin.integrate
  through the public API, "paper" projection, FixedGain / NIPID gains.
- pink_us: pink's RelativeFrameTask + FrameTask solved by its QP (daqp, else
  quadprog) with no configuration limits, then integrated.

Run:  python benchmarks/step.py [--json FILE] [--scaling] [--plot FILE.png]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from importlib import metadata

import numpy as np
import pinocchio as pin

import pinodual as pd
from pinodual.models.loading import load_model_from_string
from pinodual.models.urdf import ArmPlacement, multi_arm_urdf
from pinodual.study.results import versions

DT = 0.01
STEPS = 2000
REPEATS = 7
WARMUP = 200


def _targets(arm):
    T23 = arm.relative_placement(arm.q0)
    T12 = arm.absolute_placement(arm.q0)
    return (pin.SE3(T23.rotation, np.array([0.0, -0.5, 0.2])),
            pin.SE3(T12.rotation, np.array([0.7, 0.0, 0.5])))


def _time(step, steps=STEPS, repeats=REPEATS):
    for _ in range(WARMUP):
        step()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        samples.append((time.perf_counter() - t0) / steps * 1e6)
    return statistics.median(samples)


def bench_floor(arm):
    model, data = arm.model, arm.model.createData()
    f2, f3 = model.getFrameId("a_ee"), model.getFrameId("b_ee")
    q = arm.q0.copy()
    lwa = pin.LOCAL_WORLD_ALIGNED

    def step():
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.getFrameJacobian(model, data, f2, lwa)
        pin.getFrameJacobian(model, data, f3, lwa)

    return _time(step)


def _pinodual_step(arm, gains):
    t1, t2 = _targets(arm)
    if gains == "fixed":
        g1, g2 = pd.FixedGain(2.0), pd.FixedGain(3.0)
    else:
        g1 = pd.NIPID(6, 5.0, 1.0, 1.0, 1.0, seed=0, inputs="time-scaled", u_max=0.5)
        g2 = pd.NIPID(6, 5.0, 1.0, 1.0, 1.0, seed=1, inputs="time-scaled", u_max=0.5)
    stack = pd.TaskStack([pd.RelativePoseTask(arm, t1, g1), pd.FramePoseTask(arm, t2, g2)])
    model = arm.model
    state = {"q": arm.q0.copy(), "t": 0.0}

    def step():
        q = state["q"]
        qdot = stack.velocity(q, state["t"], DT)
        state["q"] = pin.integrate(model, q, qdot * DT)
        state["t"] += DT

    return stack, state, step


def bench_pinodual(arm, gains):
    return _time(_pinodual_step(arm, gains)[2])


def bench_pink(arm):
    try:
        import pink
        import qpsolvers
        from pink.tasks import FrameTask, RelativeFrameTask
    except ImportError:
        return None, None, None
    solver = next((s for s in ("daqp", "quadprog") if s in qpsolvers.available_solvers), None)
    if solver is None:
        return None, None, None
    t1, t2 = _targets(arm)
    rel = RelativeFrameTask("b_ee", "a_ee", position_cost=1.0, orientation_cost=1.0, gain=1.0)
    rel.set_target(t1)
    hand = FrameTask("a_ee", position_cost=1.0, orientation_cost=1.0, gain=1.0)
    hand.set_target(t2)
    tasks = [rel, hand]
    damping = 1e-8

    def make():
        conf = pink.Configuration(arm.model, arm.model.createData(), arm.q0.copy())

        def step():
            v = pink.solve_ik(conf, tasks, DT, solver=solver, damping=damping, limits=[],
                              safety_break=False)
            conf.integrate_inplace(v, DT)

        return conf, step

    conf, step = make()
    us = _time(step)
    conf, step = make()
    for _ in range(int(20.0 / DT)):  # 20 s simulated from q0
        step()
    T23 = arm.relative_placement(conf.q)
    T12 = arm.absolute_placement(conf.q)
    converged = bool(np.linalg.norm(T23.translation - t1.translation) < 1e-3
                     and np.linalg.norm(T12.translation - t2.translation) < 1e-2)
    return us, converged, solver


def bench_placo(arm):
    try:
        import placo  # noqa: F401
    except ImportError:
        return None
    return None  # placo needs its own robot wrapper; not measured when absent


def _arm_model(n_arms):
    table = pd.baxter_table()
    placements = [ArmPlacement(table, f"{chr(ord('a') + i)}_", (0.0, -0.5 * i, 0.0))
                  for i in range(n_arms)]
    return load_model_from_string(multi_arm_urdf(placements))


def scaling(dual):
    """Time per step against the number of levels (dual arm) and of DoF."""
    out = {"levels": {}, "dof": {}}
    t1, t2 = _targets(dual)
    q_ref = dual.q0.copy()
    for levels in (1, 2, 3, 4):
        tasks = [pd.RelativePoseTask(dual, t1, pd.FixedGain(2.0)),
                 pd.FramePoseTask(dual, t2, pd.FixedGain(3.0), mode="position"),
                 pd.FramePoseTask(dual, t2, pd.FixedGain(3.0), mode="orientation", name="o"),
                 pd.PostureTask(dual, q_ref, pd.FixedGain(0.5))][:levels]
        stack = pd.TaskStack(tasks)
        state = {"q": dual.q0.copy()}

        def step(stack=stack, state=state):
            qd = stack.velocity(state["q"], 0.0, DT)
            state["q"] = pin.integrate(dual.model, state["q"], qd * DT)

        out["levels"][levels] = _time(step, steps=STEPS, repeats=5)
    for n_arms in (1, 2, 4):
        model = _arm_model(n_arms)
        arm = _Model(model)
        target = pin.SE3(np.eye(3), np.array([0.6, 0.0, 0.4]))
        stack = pd.TaskStack([pd.FrameTask(arm, "a_ee", target, pd.FixedGain(2.0), name="p"),
                              pd.PostureTask(arm, np.zeros(model.nq), pd.FixedGain(0.5))])
        state = {"q": np.full(model.nq, 0.3)}

        def step(stack=stack, state=state, model=model):
            qd = stack.velocity(state["q"], 0.0, DT)
            state["q"] = pin.integrate(model, state["q"], qd * DT)

        out["dof"][model.nv] = _time(step, steps=STEPS, repeats=5)
    return out


class _Model:
    """What tasks need of an arm (model, nq, nv), for generated models of any size."""

    def __init__(self, model):
        self.model, self.nq, self.nv = model, model.nq, model.nv


def _versions():
    out = versions()
    out["machine"] = platform.machine()
    out["cpu"] = _cpu_name()
    for dist in ("pin-pink", "daqp", "quadprog"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _cpu_name():
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", default=None, metavar="FILE", help="write the numbers")
    parser.add_argument("--scaling", action="store_true", help="also levels/DoF growth")
    parser.add_argument("--plot", default=None, metavar="FILE.png", help="bar chart")
    args = parser.parse_args()

    arm = pd.DualArm.baxter(offset=(0.0, -0.5, 0.0))
    res = {"pinocchio_floor_us": bench_floor(arm),
           "pinodual_fixed_us": bench_pinodual(arm, "fixed"),
           "pinodual_nipid_us": bench_pinodual(arm, "nipid")}
    pink_us, pink_converged, solver = bench_pink(arm)
    res["pink_us"] = pink_us
    res["pink_converged"] = pink_converged
    res["pink_solver"] = solver
    res["placo_us"] = bench_placo(arm)
    res["pink_over_nipid"] = None if pink_us is None else pink_us / res["pinodual_nipid_us"]
    res["nipid_over_floor"] = res["pinodual_nipid_us"] / res["pinocchio_floor_us"]
    res["versions"] = _versions()
    if args.scaling:
        res["scaling"] = scaling(arm)

    print(f"{'variant':24s} {'us/step':>10s} {'x floor':>8s}")
    for key in ("pinocchio_floor_us", "pinodual_fixed_us", "pinodual_nipid_us", "pink_us"):
        v = res[key]
        if v is None:
            print(f"{key:24s} {'n/a':>10s}")
        else:
            print(f"{key:24s} {v:10.1f} {v / res['pinocchio_floor_us']:8.1f}")
    if pink_us is not None:
        print(f"pink / pinodual_nipid = {res['pink_over_nipid']:.1f} "
              f"(pink converged: {pink_converged}, solver {solver})")
    print(f"pinodual_nipid / floor = {res['nipid_over_floor']:.1f}")
    if args.scaling:
        print("levels:", {k: round(v, 1) for k, v in res["scaling"]["levels"].items()})
        print("dof:   ", {k: round(v, 1) for k, v in res["scaling"]["dof"].items()})
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    if args.plot:
        _plot(res, args.plot)
    return 0


def _plot(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in ("pinocchio_floor_us", "pinodual_fixed_us", "pinodual_nipid_us",
                        "pink_us") if res[k] is not None]
    ncols = 3 if "scaling" in res else 1
    fig, axes = plt.subplots(1, ncols, figsize=(5 * ncols, 4), squeeze=False)
    ax = axes[0, 0]
    ax.bar([k.replace("_us", "") for k in keys], [res[k] for k in keys],
           color=["0.5", "tab:blue", "tab:orange", "tab:red"][: len(keys)])
    ax.set_ylabel("time per control step [us]")
    ax.set_yscale("log")
    ax.tick_params(axis="x", rotation=20)
    ax.set_title("dual Baxter, 14 DoF, 2 tasks")
    if "scaling" in res:
        lv = res["scaling"]["levels"]
        axes[0, 1].plot(list(map(int, lv)), list(lv.values()), "o-")
        axes[0, 1].set_xlabel("number of priority levels")
        axes[0, 1].set_ylabel("time per step [us]")
        axes[0, 1].set_title("levels (dual arm)")
        dof = res["scaling"]["dof"]
        axes[0, 2].plot(list(map(int, dof)), list(dof.values()), "o-")
        axes[0, 2].set_xlabel("number of DoF (1, 2, 4 arms)")
        axes[0, 2].set_ylabel("time per step [us]")
        axes[0, 2].set_title("DoF (pose + posture)")
    for a in axes.flat:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
