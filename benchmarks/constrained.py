"""Cost of one constrained control step: pinodual's constrained hierarchy beside pink's QP.

Both controllers get the same problem: the paper's dual Baxter (baxter-dh, Rethink's
joint limits), the relative pose {3} in {2} and arm A's hand {2} in {1}, joint
position and velocity limits on, dt = 0.01 s. Each variant integrates the same
closed-loop run from q0 (``STEPS`` steps), repeated ``REPEATS`` times from q0; the
table gives the time per step of the fastest repeat [us] and how many steps needed the
constrained solver.

Problems:

- ``paper``: the paper's constant targets (experiment 1): the limits are rarely active,
  so most pinodual steps are the equality-only stack plus a check of the rows.
- ``stall``: the targets of experiments/constraints_cases.py's ``baxter-dh`` case,
  where scale-and-clamp stalls: the limits are active in most steps.

Variants:

- ``pinodual_cascade_us``: TaskStack(..., constraints=[JointPositionLimits,
  JointVelocityLimits]), "siciliano" projection, FixedGain, cascade of QPs on DAQP.
- ``pinodual_daqp_hierarchical_us``: the same with DAQP's hierarchical mode.
- ``pink_us``: pink's RelativeFrameTask + FrameTask with ConfigurationLimit and
  VelocityLimit, one weighted QP per step (DAQP through qpsolvers).
- ``placo_us`` (when ``import placo`` works): placo's ``update_kinematics`` +
  ``KinematicsSolver.solve(True)`` on the arm's URDF (written to a temporary file),
  relative frame task hard, frame task soft, regularisation 1e-6, floating base
  masked, joint position and velocity limits enabled (``dt`` = DT). placo's tasks
  ask for their whole error in one step, which the velocity limits make infeasible
  for the hard task, so each step sets the tasks' targets to GAIN dt of the way
  (``T exp(GAIN dt log(T^-1 T*))``, pinodual's fixed-gain law); that costs placo's
  step a few microseconds of Python.
  ``placo_converged``: both tasks' final translation errors at most ``CONVERGED``
  (1e-3 m) after the run.

Run:  python benchmarks/constrained.py [--json FILE]
``benchmarks/step.py`` can call :func:`bench_constrained` for its table.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

import pinodual as pd

DT = 0.01
GAIN = 2.0  # [1/s], every task's fixed gain
STEPS = 600
REPEATS = 7

_STALL_Q = np.array([1.171, -0.011, 0.237, 1.046, -0.645, -0.143, -0.795,
                     -0.34, -0.389, -0.838, 0.107, 0.295, 0.883, -0.615])


def targets(arm: pd.DualArm, problem: str) -> tuple[pin.SE3, pin.SE3]:
    """(T*_23, T*_12) of ``problem`` (``"paper"`` or ``"stall"``)."""
    if problem == "paper":
        T23 = arm.relative_placement(arm.q0)
        T12 = arm.hand_a_placement(arm.q0)
        return (pin.SE3(T23.rotation, np.array([0.0, -0.5, 0.2])),
                pin.SE3(T12.rotation, np.array([0.7, 0.0, 0.5])))
    return arm.relative_placement(_STALL_Q), arm.hand_a_placement(_STALL_Q)


def _time(makers: dict[str, Callable[[], Callable[[], None]]]) -> dict[str, float]:
    """Per variant, the fastest of ``REPEATS`` runs [us per step], the variants interleaved."""
    best = {name: float("inf") for name in makers}
    for _ in range(REPEATS):
        for name, make in makers.items():  # interleaved: each sees the same load
            step = make()
            t0 = time.perf_counter()
            for _ in range(STEPS):
                step()
            best[name] = min(best[name], (time.perf_counter() - t0) / STEPS * 1e6)
    return best


def _pinodual(arm: pd.DualArm, problem: str, method: str
              ) -> tuple[Callable[[], Callable[[], None]], dict[str, Any]]:
    T23, T12 = targets(arm, problem)
    info: dict[str, Any] = {}

    def make() -> Callable[[], None]:
        stack = pd.TaskStack(
            [pd.RelativePoseTask(arm, T23, pd.FixedGain(2.0)),
             pd.FramePoseTask(arm, T12, pd.FixedGain(2.0))],
            projection="siciliano",
            constraints=[pd.JointPositionLimits(arm), pd.JointVelocityLimits(arm)],
            constrained_solver=method)  # type: ignore[arg-type]
        state = {"q": arm.q0.copy(), "t": 0.0, "k": 0}

        def step() -> None:
            q = state["q"]
            qdot = stack.velocity(q, state["t"], DT)
            state["q"] = pin.integrate(arm.model, q, qdot * DT)
            state["t"] += DT
            state["k"] += 1
            if state["k"] == STEPS:
                info["constrained_steps"] = stack.constrained_steps
                info["eR_final"] = float(np.linalg.norm(stack.errors[0]))
                info["ek_final"] = float(np.linalg.norm(stack.errors[1]))
                lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
                info["inside_limits"] = bool(np.all(state["q"] >= lo)
                                             and np.all(state["q"] <= hi))

        return step

    make()()  # compile the kernels
    return make, info


def _pink(arm: pd.DualArm, problem: str
          ) -> tuple[Callable[[], Callable[[], None]] | None, dict[str, Any]]:
    try:
        import pink
        import qpsolvers
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask, RelativeFrameTask
    except ImportError:
        return None, {}
    if "daqp" not in qpsolvers.available_solvers:
        return None, {}
    T23, T12 = targets(arm, problem)
    b_ee, a_ee = arm.frames[3], arm.frames[2]
    info: dict[str, Any] = {}

    def make() -> Callable[[], None]:
        rel = RelativeFrameTask(b_ee, a_ee, position_cost=1.0, orientation_cost=1.0, gain=1.0)
        rel.set_target(T23)
        hand = FrameTask(a_ee, position_cost=1.0, orientation_cost=1.0, gain=1.0)
        hand.set_target(T12)
        limits = [ConfigurationLimit(arm.model, config_limit_gain=0.5), VelocityLimit(arm.model)]
        conf = pink.Configuration(arm.model, arm.model.createData(), arm.q0.copy())
        count = {"k": 0}

        def step() -> None:
            v = pink.solve_ik(conf, [rel, hand], DT, solver="daqp", damping=1e-8,
                              limits=limits, safety_break=False)
            conf.integrate_inplace(v, DT)
            count["k"] += 1
            if count["k"] == STEPS:
                info["eR_translation_final"] = float(np.linalg.norm(
                    arm.relative_placement(conf.q).translation - T23.translation))
                info["ek_translation_final"] = float(np.linalg.norm(
                    arm.hand_a_placement(conf.q).translation - T12.translation))

        return step

    return make, info


CONVERGED = 1e-3
"""Largest final translation error [m] of both tasks for a run to count as converged."""


def _placo(arm: pd.DualArm, problem: str, urdf_path: Path
           ) -> tuple[Callable[[], Callable[[], None]] | None, dict[str, Any]]:
    """placo's KinematicsSolver with its joint position and velocity limits on."""
    try:
        import placo
    except ImportError:
        return None, {}
    from placo_problem import placo_problem

    T23, T12 = targets(arm, problem)
    T_w1 = arm.state(arm.q0, [arm.frames[1]]).placement(arm.frames[1])
    T_w2 = (T_w1 * T12).homogeneous
    info: dict[str, Any] = {}

    def make() -> Callable[[], None]:
        robot, solver, rel, hand, names = placo_problem(placo, urdf_path, arm, T23, T12, DT,
                                                        limits=True)
        count = {"k": 0}

        a_ee, b_ee = arm.frames[2], arm.frames[3]
        T23_goal, Tw2_goal = T23, pin.SE3(T_w2)

        def step() -> None:
            robot.update_kinematics()
            # placo's tasks ask for the whole error in one step, which the velocity limits
            # make infeasible for the hard task: each step asks for GAIN dt of it instead
            # (the first-order law of pinodual's FixedGain(GAIN))
            T_ab = pin.SE3(robot.get_T_a_b(a_ee, b_ee))
            rel.T_a_b = (T_ab * pin.exp6(GAIN * DT * pin.log6(T_ab.inverse() * T23_goal))
                         ).homogeneous
            T_w = pin.SE3(robot.get_T_world_frame(a_ee))
            hand.T_world_frame = (T_w * pin.exp6(GAIN * DT * pin.log6(T_w.inverse() * Tw2_goal))
                                  ).homogeneous
            solver.solve(True)
            count["k"] += 1
            if count["k"] == STEPS:
                q = np.array([robot.get_joint(name) for name in names])
                eR = float(np.linalg.norm(arm.relative_placement(q).translation
                                          - T23.translation))
                ek = float(np.linalg.norm(arm.hand_a_placement(q).translation
                                          - T12.translation))
                lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
                info.update(eR_translation_final=eR, ek_translation_final=ek,
                            converged=bool(max(eR, ek) <= CONVERGED),
                            inside_limits=bool(np.all(q >= lo) and np.all(q <= hi)))

        return step

    return make, info


def bench_constrained(arm: pd.DualArm | None = None) -> dict[str, Any]:
    """Time per step [us] of every variant on both problems, and what the runs reached."""
    arm = arm if arm is not None else pd.DualArm.preset("baxter-dh")
    out: dict[str, Any] = {"steps": STEPS, "repeats": REPEATS, "dt": DT}
    with tempfile.TemporaryDirectory() as tmp:
        urdf_path = Path(tmp) / "dual_arm.urdf"
        if arm.urdf is not None:
            urdf_path.write_bytes(arm.urdf)
        for problem in ("paper", "stall"):
            row: dict[str, Any] = {}
            makers: dict[str, Callable[[], Callable[[], None]]] = {}
            for key, method in (("pinodual_cascade", "cascade"),
                                ("pinodual_daqp_hierarchical", "daqp-hierarchical")):
                makers[key], row[key] = _pinodual(arm, problem, method)
            pink_make, row["pink"] = _pink(arm, problem)
            if pink_make is not None:
                makers["pink"] = pink_make
            placo_make, row["placo"] = (_placo(arm, problem, urdf_path) if arm.urdf is not None
                                        else (None, {}))
            if placo_make is not None:
                makers["placo"] = placo_make
            times = _time(makers)
            for key in ("pinodual_cascade", "pinodual_daqp_hierarchical", "pink", "placo"):
                row[f"{key}_us"] = times.get(key)
            for key in ("pink", "placo"):
                if row[f"{key}_us"] is not None:
                    row[f"{key}_over_pinodual"] = (row[f"{key}_us"]
                                                   / row["pinodual_daqp_hierarchical_us"])
            row["placo_converged"] = row["placo"].get("converged")
            out[problem] = row
    return out


def recorded_problems(arm: pd.DualArm, problem: str = "stall"
                      ) -> list[tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray,
                                      np.ndarray, np.ndarray]]:
    """The constrained problems (levels, C, lower, upper) of one closed-loop run."""
    T23, T12 = targets(arm, problem)
    stack = pd.TaskStack(
        [pd.RelativePoseTask(arm, T23, pd.FixedGain(2.0)),
         pd.FramePoseTask(arm, T12, pd.FixedGain(2.0))],
        projection="siciliano",
        constraints=[pd.JointPositionLimits(arm), pd.JointVelocityLimits(arm)])
    q, t, out = arm.q0.copy(), 0.0, []
    for _ in range(STEPS):
        before = stack.constrained_steps
        qdot = stack.velocity(q, t, DT)
        if stack.constrained_steps > before:
            rows = [c.rows(stack.state, DT) for c in stack.constraints]
            out.append(([(stack._J[sl].copy(), stack._r[sl].copy())
                         for sl in stack._level_slices],
                        np.vstack([r.A for r in rows]),
                        np.concatenate([r.lower for r in rows]),
                        np.concatenate([r.upper for r in rows])))
        q = pin.integrate(arm.model, q, qdot * DT)
        t += DT
    return out


def _raw_daqp(levels: list[tuple[np.ndarray, np.ndarray]], C: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> np.ndarray:
    """DAQP's hierarchical mode on the levels as they are (rows not equalised)."""
    import daqp

    nv = C.shape[1]
    blocks = [C, *(J for J, _ in levels), np.eye(nv)]
    lo = np.concatenate([lower, *(r for _, r in levels), np.zeros(nv)])
    hi = np.concatenate([upper, *(r for _, r in levels), np.zeros(nv)])
    breaks = np.cumsum([b.shape[0] for b in blocks]).astype(np.int32)
    x, *_ = daqp.solve(None, None, np.vstack(blocks), hi, lo,
                       np.zeros(lo.shape[0], dtype=np.int32), break_points=breaks)
    return np.asarray(x)


def compare_methods(arm: pd.DualArm | None = None) -> dict[str, Any]:
    """Both methods (and DAQP's raw hierarchical mode) on the stall run's constrained steps.

    Times one :func:`solve_hierarchy` call (fastest of 5 passes over the problems, the
    variants interleaved)
    and compares the answers: the largest relative qdot difference from the
    cascade, and per level the largest excess of the residual over the cascade's.
    ``daqp-hierarchical-guess`` passes each problem the previous one's active bounds
    as ``guess``, as TaskStack does (``certified``: how many answers came from it).
    """
    from pinodual.control.hierarchy import solve_hierarchy

    arm = arm if arm is not None else pd.DualArm.preset("baxter-dh")
    probs = recorded_problems(arm)
    ref = [solve_hierarchy(p[0], p[1], p[2], p[3], method="cascade").qdot for p in probs]
    out: dict[str, Any] = {"problems": len(probs)}
    variants: dict[str, Callable[[Any], np.ndarray]] = {
        "daqp-hierarchical": lambda p: solve_hierarchy(p[0], p[1], p[2], p[3],
                                                       method="daqp-hierarchical").qdot,
        "cascade": lambda p: solve_hierarchy(p[0], p[1], p[2], p[3], method="cascade").qdot,
        "daqp-raw": lambda p: _raw_daqp(*p),
    }
    last: dict[str, Any] = {"active": None}

    def guessed(p: Any) -> np.ndarray:
        # as TaskStack does: the previous problem's active bounds as the first guess
        guess = last["active"] if last["active"] is not None else np.zeros(C_nv, np.int8)
        res = solve_hierarchy(p[0], p[1], p[2], p[3], method="daqp-hierarchical",
                              guess=guess)
        last["active"] = res.active
        last["certified"] += res.certified
        return res.qdot

    C_nv = probs[0][1].shape[1]
    variants["daqp-hierarchical-guess"] = guessed
    best = dict.fromkeys(variants, float("inf"))
    answers: dict[str, list[np.ndarray]] = {}
    certified = 0
    for _ in range(5):  # the variants interleaved: each pass sees the same load
        for name, solve in variants.items():
            last.update(active=None, certified=0)
            t0 = time.perf_counter()
            answers[name] = [solve(p) for p in probs]
            best[name] = min(best[name], (time.perf_counter() - t0) / len(probs) * 1e6)
            if name == "daqp-hierarchical-guess":
                certified = last["certified"]
    for name in variants:
        xs = answers[name]
        diff = max(float(np.abs(x - r).max() / np.abs(r).max())
                   for x, r in zip(xs, ref, strict=True))
        excess = [max(float(np.linalg.norm(J @ x - rr) - np.linalg.norm(J @ r - rr))
                      for x, r, p in zip(xs, ref, probs, strict=True) for J, rr in [p[0][k]])
                  for k in range(2)]
        viol = max(float(max(0.0, np.max(p[2] - p[1] @ x), np.max(p[1] @ x - p[3])))
                   for x, p in zip(xs, probs, strict=True))
        out[name] = {"us_per_solve": best[name], "max_rel_qdot_diff_from_cascade": diff,
                     "max_level_residual_excess": excess, "max_row_violation": viol}
        if name == "daqp-hierarchical-guess":
            out[name]["certified"] = certified
    return out


def main() -> int:
    """Print the table (and write it as JSON with ``--json``)."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", help="write the numbers to this file")
    parser.add_argument("--methods", action="store_true",
                        help="also compare the solver methods on the stall run's problems")
    args = parser.parse_args()
    res = bench_constrained()
    if args.methods:
        res["methods"] = compare_methods()
        for name, row in res["methods"].items():
            print(f"{name}: {row}")
    for problem in ("paper", "stall"):
        row = res[problem]
        print(f"{problem}:")
        for key in ("pinodual_cascade_us", "pinodual_daqp_hierarchical_us", "pink_us",
                    "placo_us"):
            value = row[key]
            print(f"  {key:32s} {'n/a' if value is None else f'{value:9.1f}'}")
        for key in ("pinodual_cascade", "pinodual_daqp_hierarchical", "pink", "placo"):
            print(f"  {key:32s} {row[key]}")
        for key in ("pink", "placo"):
            if f"{key}_over_pinodual" in row:
                print(f"  {key} / pinodual (default daqp-hierarchical) = "
                      f"{row[f'{key}_over_pinodual']:.1f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(res, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
