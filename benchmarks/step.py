"""Cost of one control step, side by side in one process: Pinocchio's floor, pinodual, pink, placo.

One process, one machine. Each variant runs STEPS steps after a warm-up, REPEATS
times; the table gives the median CPU time per step [us] (``time.thread_time``).

- pinocchio_floor_us: computeJointJacobians + updateFramePlacements + two
  getFrameJacobian(LOCAL_WORLD_ALIGNED), nothing else.
- pinodual_fixed_us / pinodual_nipid_us: TaskStack.velocity + pin.integrate
  through the public API, "paper" projection, FixedGain / NIPID gains, on the
  paper's dual Baxter (primary relative pose, secondary arm-A pose).
- pink_us: pink's RelativeFrameTask + FrameTask solved by its QP (daqp, else
  quadprog) with no configuration limits, then integrated.
- placo_us: placo's update_kinematics + KinematicsSolver.solve(True) on the same
  URDF (written to a temporary file), relative frame task hard, frame task soft,
  regularisation 1e-6, floating base masked, no limits.
- levels: the step with 1..6 priority levels, each adding one task type.
- user_task: a task written against the public Task interface (plain numpy error
  and Jacobian), through terms_into, and with its terms compiled (Task.kernel_terms,
  pinodual.control.compiled), beside the same task built in.
- user_gain: the secondary task's FixedGain against a user provider of the same
  u = K e, plain numpy and with its command compiled (GainProvider.kernel_gain).
- dof (``--scaling``): a pose task over a posture on 1, 2 and 4 generated arms (7, 14, 28 DoF).
- constrained (``--constrained``): the constrained step (joint position and velocity
  limits) beside pink and placo with their limits on, from benchmarks/constrained.py.

pink and placo are measured when importable (``pip install . placo pin-pink`` in
one virtual environment gives all three on one Pinocchio, see docs/performance.md).

With ``--runs N`` the whole measurement is repeated N times in the process and every
number and every ratio reported is its median over the runs (ratios are taken within
each run first): on a shared machine single runs move by tens of percent.

Run:  python benchmarks/step.py [--json FILE] [--plot FILE.png] [--quick] [--scaling]
      [--constrained] [--runs N]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

import numpy as np
import pinocchio as pin

import pinodual as pd
from pinodual.study.results import versions

DT = 0.01
STEPS = 2000
REPEATS = 7
WARMUP = 200
CONVERGE_STEPS = int(20.0 / DT)  # 20 s simulated


def _targets(arm):
    """T*_23 (frame {3} in {2}) and T*_12 (frame {2} in {1}), as in the constant experiment."""
    T23 = arm.relative_placement(arm.q0)
    T12 = arm.hand_a_placement(arm.q0)
    return (pin.SE3(T23.rotation, np.array([0.0, -0.5, 0.2])),
            pin.SE3(T12.rotation, np.array([0.7, 0.0, 0.5])))


def _time(step, steps=STEPS, repeats=REPEATS):
    """Median over ``repeats`` of the CPU time of this thread per step [us].

    Thread CPU time (``time.thread_time``) rather than wall time, so that other
    jobs on a shared machine do not count; every variant runs in this one thread.
    """
    for _ in range(WARMUP):
        step()
    samples = []
    for _ in range(repeats):
        t0 = time.thread_time()
        for _ in range(steps):
            step()
        samples.append((time.thread_time() - t0) / steps * 1e6)
    return statistics.median(samples)


def _time_interleaved(steps_by_key, steps=STEPS, repeats=REPEATS):
    """:func:`_time` of several variants, their repeats taken in turn (each sees the same load)."""
    for step in steps_by_key.values():
        for _ in range(WARMUP):
            step()
    samples = {key: [] for key in steps_by_key}
    for _ in range(repeats):
        for key, step in steps_by_key.items():
            t0 = time.thread_time()
            for _ in range(steps):
                step()
            samples[key].append((time.thread_time() - t0) / steps * 1e6)
    return {key: statistics.median(v) for key, v in samples.items()}


def _reached(arm, q, t1, t2):
    """Primary within 1 mm and secondary within 1 cm of their targets at q."""
    T23 = arm.relative_placement(q)
    T12 = arm.hand_a_placement(q)
    return bool(np.linalg.norm(T23.translation - t1.translation) < 1e-3
                and np.linalg.norm(T12.translation - t2.translation) < 1e-2)


def bench_floor(arm):
    model, data = arm.model, arm.model.createData()
    f2, f3 = model.getFrameId(arm.frames[2]), model.getFrameId(arm.frames[3])
    q = arm.q0.copy()
    lwa = pin.LOCAL_WORLD_ALIGNED

    def step():
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.getFrameJacobian(model, data, f2, lwa)
        pin.getFrameJacobian(model, data, f3, lwa)

    return _time(step)


class _Run:
    """A step: qdot from the stack, then pin.integrate, time advancing by DT."""

    def __init__(self, stack, model, q0):
        self.stack, self.model, self.q, self.t = stack, model, q0.copy(), 0.0

    def __call__(self):
        self.q = pin.integrate(self.model, self.q, self.stack.velocity(self.q, self.t, DT) * DT)
        self.t += DT


def _run(stack, model, q0):
    run = _Run(stack, model, q0)
    return run, run


def _gains(kind):
    if kind == "fixed":
        return pd.FixedGain(2.0), pd.FixedGain(3.0)
    return (pd.NIPID(6, 5.0, 1.0, 1.0, 1.0, seed=0, inputs="time-scaled", u_max=0.5),
            pd.NIPID(6, 5.0, 1.0, 1.0, 1.0, seed=1, inputs="time-scaled", u_max=0.5))


def bench_pinodual(arm, gains):
    t1, t2 = _targets(arm)
    g1, g2 = _gains(gains)
    stack = pd.TaskStack([pd.RelativePoseTask(arm, t1, g1), pd.FramePoseTask(arm, t2, g2)])
    us = _time(_run(stack, arm.model, arm.q0)[1])
    g1, g2 = _gains(gains)
    stack = pd.TaskStack([pd.RelativePoseTask(arm, t1, g1), pd.FramePoseTask(arm, t2, g2)])
    run, _ = _run(stack, arm.model, arm.q0)
    for _ in range(CONVERGE_STEPS):
        run()
    return us, _reached(arm, run.q, t1, t2)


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
    rel = RelativeFrameTask(arm.frames[3], arm.frames[2], position_cost=1.0,
                            orientation_cost=1.0, gain=1.0)
    rel.set_target(t1)
    hand = FrameTask(arm.frames[2], position_cost=1.0, orientation_cost=1.0, gain=1.0)
    hand.set_target(arm.state(arm.q0, [arm.frames[1]]).placement(arm.frames[1]) * t2)
    tasks = [rel, hand]

    def make():
        conf = pink.Configuration(arm.model, arm.model.createData(), arm.q0.copy())

        def step():
            v = pink.solve_ik(conf, tasks, DT, solver=solver, damping=1e-8, limits=[],
                              safety_break=False)
            conf.integrate_inplace(v, DT)

        return conf, step

    us = _time(make()[1])
    conf, step = make()
    for _ in range(CONVERGE_STEPS):
        step()
    return us, _reached(arm, conf.q, t1, t2), solver


def bench_placo(arm):
    """placo on the same URDF and targets; (us, converged) or (None, None) without placo."""
    try:
        import placo
    except ImportError:
        return None, None
    if arm.urdf is None:
        return None, None
    from placo_problem import placo_problem

    t1, t2 = _targets(arm)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "dual_arm.urdf"
        path.write_bytes(arm.urdf)

        def make():
            robot, solver, _, _, _ = placo_problem(placo, path, arm, t1, t2, DT,
                                                   limits=False)

            def step():
                robot.update_kinematics()
                solver.solve(True)

            return robot, step

        us = _time(make()[1])
        robot, step = make()
        for _ in range(CONVERGE_STEPS):
            step()
        q = np.array([robot.get_joint(name) for name in arm.model.names[1:]])
    return us, _reached(arm, q, t1, t2)


class UserPosition(pd.Task):
    """World position of one frame, written as a user would: plain numpy on the public API."""

    def __init__(self, arm, frame, target, gain):
        super().__init__(arm, "user", 3, gain, frames=(frame,))
        self.frame = frame
        self.p = np.array(target, dtype=float)

    def error(self, state, t):
        return self.p - state.homogeneous(self.frame)[:3, 3]

    def jacobian(self, state, t):
        return state.jacobian(self.frame)[:3]


class UserPositionInto(UserPosition):
    """The same task on the documented fast path: terms_into writes into the stack's rows."""

    def terms_into(self, state, t, error, jacobian, feedforward):
        H, J = state.frame_arrays(self.frame)
        np.subtract(self.p, H[:3, 3], out=error)
        jacobian[:] = J[:3]
        feedforward[:] = 0.0


def _compiled_hooks():
    """The user task and provider of docs/api.md with compiled hooks, or None (older pinodual)."""
    try:
        from pinodual.control.compiled import compiled_gain, compiled_terms
        from pinodual.control.gains.provider import KernelGain
        from pinodual.control.tasks.task import KernelTerms
    except ImportError:
        return None

    @compiled_terms
    def position_terms(t, H, J, q, frames, params, e, J_task, xd):
        f = frames[0]
        for i in range(3):
            e[i] = params[i] - H[f, i, 3]
            xd[i] = 0.0
            for c in range(J.shape[2]):
                J_task[i, c] = J[f, i, c]
        return True

    @compiled_gain
    def proportional(dt, e, state, u):
        for i in range(e.shape[0]):
            u[i] = state[0] * e[i]
        return -1

    class UserPositionCompiled(UserPosition):
        """The same task with its terms compiled (Task.kernel_terms)."""

        def kernel_terms(self, state):
            return KernelTerms.compiled(position_terms, self.p)

    class UserProportionalCompiled(UserProportional):
        """The same provider with its command compiled (GainProvider.kernel_gain)."""

        def __init__(self, K):
            super().__init__(K)
            self.state = np.array([float(K)])

        def kernel_gain(self, dim):
            return KernelGain.compiled(proportional, self.state)

    return UserPositionCompiled, UserProportionalCompiled


class UserProportional(pd.GainProvider):
    """u = K e, written as a user would: plain numpy in __call__."""

    def __init__(self, K):
        self.K = float(K)

    def __call__(self, error, dt):
        return self.K * error


def _level_tasks(arm):
    """Level k adds: pose, position, orientation, posture, joint subset, weighted level."""
    t1, t2 = _targets(arm)
    a_joints = [int(i) for i in arm.a_idx[:2]]
    return [
        pd.RelativePoseTask(arm, t1, pd.FixedGain(2.0)),
        pd.FramePoseTask(arm, t2, pd.FixedGain(3.0), mode="position"),
        pd.FramePoseTask(arm, t2, pd.FixedGain(3.0), mode="orientation", name="o"),
        pd.PostureTask(arm, arm.q0, pd.FixedGain(0.5)),
        pd.JointTask(arm, a_joints, arm.q0[arm.a_idx[:2]], pd.FixedGain(0.5), name="j"),
        [pd.FrameTask(arm, arm.frames[3], pin.SE3(np.eye(3), np.array([0.6, -0.4, 0.4])),
                      pd.FixedGain(1.0), mode="position", name="w1", weight=2.0),
         pd.PostureTask(arm, arm.q0, pd.FixedGain(0.2), name="w2", weight=0.5)],
    ]


def bench_levels(arm, steps):
    out = {}
    tasks = _level_tasks(arm)
    for k in range(1, 7):
        stack = pd.TaskStack(tasks[:k])
        out[str(k)] = _time(_run(stack, arm.model, arm.q0)[1], steps=steps, repeats=5)
        out[f"{k}_fallbacks"] = stack.fallbacks
    return out


def bench_user(arm, steps):
    t1, _ = _targets(arm)
    p = arm.state(arm.q0, [arm.frames[2]]).homogeneous(arm.frames[2])[:3, 3] + [0.05, 0, 0]
    out = {}
    cases = {
        "builtin_us": pd.FrameTask(arm, arm.frames[2], pin.SE3(np.eye(3), p), pd.FixedGain(2.0),
                                   mode="position", name="user"),
        "user_numpy_us": UserPosition(arm, arm.frames[2], p, pd.FixedGain(2.0)),
        "user_terms_into_us": UserPositionInto(arm, arm.frames[2], p, pd.FixedGain(2.0)),
    }
    hooks = _compiled_hooks()
    if hooks is not None:
        cases["user_compiled_us"] = hooks[0](arm, arm.frames[2], p, pd.FixedGain(2.0))
    else:
        out["user_compiled_us"] = None
    stepping = {}
    for key, task in cases.items():
        stack = pd.TaskStack([pd.RelativePoseTask(arm, t1, pd.FixedGain(2.0)), task])
        try:
            step = _run(stack, arm.model, arm.q0)[1]
            step()
            stepping[key] = step
        except AttributeError:  # an older pinodual without KinematicState.frame_arrays
            out[key] = None
    out.update(_time_interleaved(stepping, steps=steps, repeats=REPEATS))
    for key in ("user_numpy", "user_terms_into", "user_compiled"):
        us = out[f"{key}_us"]
        out[f"{key}_over_builtin"] = None if us is None else us / out["builtin_us"]
    return out


def bench_user_gain(arm, steps):
    """The constant experiment's two tasks, the secondary one's FixedGain(3) against a user
    provider of the same u = K e: plain numpy, and with its command compiled."""
    t1, t2 = _targets(arm)
    hooks = _compiled_hooks()
    gains = {"builtin_us": lambda: pd.FixedGain(3.0),
             "user_numpy_us": lambda: UserProportional(3.0)}
    out: dict[str, float | None] = {}
    if hooks is not None:
        gains["user_compiled_us"] = lambda: hooks[1](3.0)
    else:
        out["user_compiled_us"] = None
    stepping = {}
    for key, gain in gains.items():
        stack = pd.TaskStack([pd.RelativePoseTask(arm, t1, pd.FixedGain(2.0)),
                              pd.FramePoseTask(arm, t2, gain())])
        step = _run(stack, arm.model, arm.q0)[1]
        step()
        stepping[key] = step
    out.update(_time_interleaved(stepping, steps=steps, repeats=REPEATS))
    for key in ("user_numpy", "user_compiled"):
        us = out[f"{key}_us"]
        out[f"{key}_over_builtin"] = None if us is None else us / out["builtin_us"]
    return out


class _Arms:
    """What tasks read of an arm (model, nq, nv, frames), for generated models of any size."""

    def __init__(self, model):
        self.model, self.nq, self.nv, self.frames = model, model.nq, model.nv, {}


def bench_dof(steps):
    """us/step of a pose task of arm a's hand over a posture, on 1, 2 and 4 generated arms."""
    from pinodual.models.loading import load_model_from_string
    from pinodual.models.urdf import ArmPlacement, multi_arm_urdf

    out = {}
    for n_arms in (1, 2, 4):
        placements = [ArmPlacement(pd.baxter_table(), f"{chr(ord('a') + i)}_",
                                   (0.0, -0.5 * i, 0.0)) for i in range(n_arms)]
        arm = _Arms(load_model_from_string(multi_arm_urdf(placements)))
        q0 = np.full(arm.nq, 0.3)
        target = pin.SE3(np.eye(3), np.array([0.6, 0.0, 0.4]))
        stack = pd.TaskStack([pd.FrameTask(arm, "a_ee", target, pd.FixedGain(2.0), name="p"),
                              pd.PostureTask(arm, np.zeros(arm.nq), pd.FixedGain(0.5))])
        out[str(arm.nv)] = _time(_run(stack, arm.model, q0)[1], steps=steps, repeats=5)
    return out


def _versions():
    out = versions()
    out["machine"] = platform.machine()
    out["cpu"] = _cpu_name()
    for dist in ("pin", "pin-pink", "daqp", "quadprog", "placo", "numba"):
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
    parser.add_argument("--plot", default=None, metavar="FILE.png", help="bar chart")
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    parser.add_argument("--scaling", action="store_true",
                        help="also the cost against the DoF (1, 2 and 4 generated arms)")
    parser.add_argument("--constrained", action="store_true",
                        help="also the constrained step beside pink and placo with their "
                             "limits on (benchmarks/constrained.py)")
    parser.add_argument("--runs", type=int, default=1, metavar="N",
                        help="repeat the whole measurement N times and report the median "
                             "of every number and every ratio over the runs (default 1)")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error("--runs must be at least 1")
    steps = 300 if args.quick else STEPS
    runs = [measure(args, steps) for _ in range(args.runs)]
    res = _median_of(runs) if len(runs) > 1 else runs[0]
    res["runs"] = len(runs)
    res["versions"] = _versions()
    report(res, args)
    return 0


def _median_of(runs):
    """Every numeric leaf as the median over the runs (booleans: all runs agree, else None)."""
    first = runs[0]
    if isinstance(first, dict):
        return {k: _median_of([r[k] for r in runs]) for k in first}
    if isinstance(first, list):
        return [_median_of([r[i] for r in runs]) for i in range(len(first))]
    if isinstance(first, bool) or first is None or isinstance(first, str):
        return first if all(r == first for r in runs) else None
    return statistics.median(runs)


def measure(args, steps):
    """One run of every benchmark asked for, with its ratios."""
    arm = pd.DualArm.baxter(offset=(0.0, -0.5, 0.0))
    res: dict[str, object] = {"pinocchio_floor_us": bench_floor(arm)}
    res["pinodual_fixed_us"], res["pinodual_fixed_converged"] = bench_pinodual(arm, "fixed")
    res["pinodual_nipid_us"], res["pinodual_nipid_converged"] = bench_pinodual(arm, "nipid")
    res["placo_us"], res["placo_converged"] = bench_placo(arm)
    res["pink_us"], res["pink_converged"], res["pink_solver"] = bench_pink(arm)
    res["levels"] = bench_levels(arm, steps)
    res["user_task"] = bench_user(arm, steps)
    res["user_gain"] = bench_user_gain(arm, steps)
    res["dof"] = bench_dof(steps) if args.scaling else None
    if args.constrained:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from constrained import bench_constrained

        res["constrained"] = bench_constrained()
    else:
        res["constrained"] = None
    floor = float(res["pinocchio_floor_us"])
    fixed, nipid = float(res["pinodual_fixed_us"]), float(res["pinodual_nipid_us"])
    res["fixed_over_floor"] = fixed / floor
    res["nipid_over_floor"] = nipid / floor
    placo_us = res["placo_us"]
    res["fixed_over_placo"] = None if placo_us is None else fixed / float(placo_us)
    res["nipid_over_placo"] = None if placo_us is None else nipid / float(placo_us)
    res["pink_over_nipid"] = None if res["pink_us"] is None else float(res["pink_us"]) / nipid
    lv = res["levels"]
    res["level_increments_over_floor"] = [
        (lv[str(k)] - lv[str(k - 1)]) / floor for k in range(2, 7)]  # type: ignore[index]
    return res


def report(res, args):
    """Print the table; write the JSON and the plot when asked."""
    floor = float(res["pinocchio_floor_us"])
    lv = res["levels"]
    print(f"runs: {res['runs']} (medians over the runs)")
    print(f"{'variant':28s} {'us/step':>9s} {'x floor':>8s}")
    rows = [(k, res[k]) for k in ("pinocchio_floor_us", "pinodual_fixed_us",
                                  "pinodual_nipid_us", "placo_us", "pink_us")]
    rows += [(f"levels {k}", lv[str(k)]) for k in range(1, 7)]  # type: ignore[index]
    rows += [(k, v) for k, v in res["user_task"].items() if k.endswith("_us")]  # type: ignore[union-attr]
    rows += [(f"gain {k}", v) for k, v in res["user_gain"].items() if k.endswith("_us")]  # type: ignore[union-attr]
    for key, v in rows:
        if v is None or isinstance(v, bool):
            print(f"{key:28s} {'n/a':>9s}")
        else:
            print(f"{key:28s} {v:9.2f} {float(v) / floor:8.2f}")
    if res["dof"]:
        rows_dof = res["dof"]
        print("DoF:", {k: round(v, 2) for k, v in rows_dof.items()})  # type: ignore[union-attr]
    if res["constrained"]:
        print("constrained:", json.dumps(res["constrained"], indent=1))
    print(f"placo converged: {res['placo_converged']}, pink converged: {res['pink_converged']}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    if args.plot:
        _plot(res, args.plot)


def _plot(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in ("pinocchio_floor_us", "pinodual_fixed_us", "pinodual_nipid_us",
                        "placo_us", "pink_us") if res[k] is not None]
    colours = {"pinocchio_floor_us": "0.5", "pinodual_fixed_us": "tab:blue",
               "pinodual_nipid_us": "tab:cyan", "placo_us": "tab:green", "pink_us": "tab:red"}
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    ax = axes[0]
    ax.bar([k.replace("_us", "") for k in keys], [res[k] for k in keys],
           color=[colours[k] for k in keys])
    ax.set_ylabel("time per control step [us]")
    ax.set_yscale("log")
    ax.tick_params(axis="x", rotation=20)
    ax.set_title("dual Baxter, 14 DoF, 2 levels")
    lv = res["levels"]
    ks = list(range(1, 7))
    axes[1].plot(ks, [lv[str(k)] for k in ks], "o-", label="pinodual")
    floor = res["pinocchio_floor_us"]
    axes[1].plot(ks, [lv["1"] + 3 * floor * (k - 1) for k in ks], "--", color="0.5",
                 label="+3 x floor per level")
    axes[1].set_xticks(ks, ["pose", "+position", "+orient.", "+posture", "+joints",
                            "+weighted"], rotation=20)
    axes[1].set_ylabel("time per step [us]")
    axes[1].set_title("priority levels (dual arm)")
    axes[1].legend()
    ut = res["user_task"]
    names = [k for k in ("builtin_us", "user_numpy_us", "user_terms_into_us") if ut[k]]
    labels = {"builtin_us": "built in", "user_numpy_us": "user (numpy)",
              "user_terms_into_us": "user (terms_into)"}
    axes[2].bar([labels[k] for k in names], [ut[k] for k in names],
                color=["tab:blue", "tab:orange", "tab:purple"][: len(names)])
    axes[2].set_ylabel("time per step [us]")
    axes[2].set_title("relative pose + a position task")
    for a in axes.flat:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
