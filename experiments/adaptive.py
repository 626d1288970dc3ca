"""The adaptive gain against the tuned fixed gains: the seed study and off-design set-ups.

1. Seed study: the four experiment files (constant, sinusoidal on Table 1's arms,
   and their real-Baxter versions) x both projections, the adaptive gain with
   20 random initial gains (seeds 0-19, the ``[adaptive]`` defaults) against the
   fixed gains K1 = 2, K2 = 3 of the files, under the same projection and limits.
2. Off-design: set-ups none of the parameters were chosen on. For each robot
   (``baxter-dh``, ``baxter``, ``panda-pair``) and each draw i of
   ``numpy.random.default_rng(1000 + i)``: a start configuration drawn around the
   robot's q0, a target configuration drawn around the start, whose relative pose
   T_23 and hand pose T_12 become the targets (so both are reachable together), and
   with probability 1/2 a sinusoid on each target (random axis, 0.05-0.1 m,
   0.05-0.3 Hz); both projections; adaptive (seed i) against fixed (K1 = 2, K2 = 3).
3. Sensitivity: each ``[adaptive]`` parameter changed alone (a third and three times
   its default, or the integral off), on the seed study's eight cases with seeds
   0-4: how many runs converge, and the worst ratio of the adaptive gain's IAE to
   the fixed gains'.
4. Other steps: the eight cases at dt = 0.02 s and 0.005 s (the files' 0.01 s changed,
   nothing else), seeds 0-2, against the fixed gains at the same step.

Run:  python experiments/adaptive.py [--out experiments/adaptive.json] [--seeds 20]
      [--draws 10]
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pinodual.control.tasks.frame import frame_pose
from pinodual.study.experiments import (
    Experiment,
    experiment_from_dict,
    load_experiment,
    make_arm,
    run_experiment,
)
from pinodual.study.results import result_metrics, versions

HERE = Path(__file__).parent
FILES = ("constant", "sinusoidal", "constant_baxter", "sinusoidal_baxter")
PROJECTIONS = ("paper", "siciliano")


def _row(exp: Experiment, gains: str, seed: int | None = None) -> dict[str, Any]:
    result, cfg = run_experiment(exp, gains, seed=seed)
    m = result_metrics(result, cfg)
    return {"seed": seed, "converged": m["converged"],
            "primary_iae": m["primary"]["iae_translation"],
            "secondary_iae": m["secondary"]["iae_translation"],
            "primary_final": m["primary"]["final_translation"],
            "secondary_final": m["secondary"]["final_translation"],
            "velocity_scaled_samples": m["velocity_scaled_samples"],
            "position_limited_samples": m["position_limited_samples"],
            "max_joint_speed_ratio": float(np.max(np.abs(result.qdot)
                                                  / make_arm(cfg).model.velocityLimit))}


def _stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"runs": len(rows), "converged": sum(r["converged"] for r in rows),
                           "velocity_scaled_samples": max(r["velocity_scaled_samples"]
                                                          for r in rows),
                           "max_joint_speed_ratio": max(r["max_joint_speed_ratio"]
                                                        for r in rows)}
    for key in ("primary_iae", "secondary_iae"):
        v = np.array([r[key] for r in rows], dtype=float)
        out[key] = {"median": float(np.median(v)), "worst": float(v.max())}
    return out


def seed_study(seeds: int) -> dict[str, Any]:
    """Every file x projection: fixed once, adaptive for seeds 0..seeds-1."""
    cases: dict[str, Any] = {}
    for name in FILES:
        exp = load_experiment(HERE / f"{name}.toml")
        for projection in PROJECTIONS:
            exp.data["simulation"]["projection"] = projection
            fixed = _row(exp, "fixed")
            rows = [_row(exp, "adaptive", seed) for seed in range(seeds)]
            cases[f"{name}/{projection}"] = {"fixed": fixed, "adaptive": _stats(rows),
                                             "rows": rows}
            print(f"{name}/{projection}: {cases[f'{name}/{projection}']['adaptive']}",
                  flush=True)
    return cases


def _base(robot: str) -> dict[str, Any]:
    exp = load_experiment(HERE / ("constant_baxter.toml" if robot == "baxter"
                                  else "constant.toml"))
    data = copy.deepcopy(exp.data)
    if robot == "panda-pair":
        data["robot"] = {"preset": "panda-pair"}
        for level in data["levels"]:
            for task in level["tasks"]:
                task["frame"], task["reference"] = {"R": (3, 2), "k": (2, 1)}[task["name"]]
    data.pop("nipid", None)
    data.pop("nipid_scaled", None)
    return data


def _pose(arm: Any, q: np.ndarray, frame: str | int, reference: str | int) -> pin.SE3:
    f = arm.frames[frame] if isinstance(frame, int) else frame
    r = arm.frames[reference] if isinstance(reference, int) else reference
    return frame_pose(arm.state(q, [f, r]), f, r)


def _draw(robot: str, i: int) -> dict[str, Any]:
    """One off-design set-up (see the module docstring)."""
    rng = np.random.default_rng(1000 + i)
    data = _base(robot)
    arm = make_arm(experiment_from_dict(data).resolved("fixed"))
    lo = arm.model.lowerPositionLimit + 0.15
    hi = arm.model.upperPositionLimit - 0.15
    q_start = np.clip(arm.q0 + rng.uniform(-0.4, 0.4, arm.nq), lo, hi)
    q_goal = np.clip(q_start + rng.uniform(-0.6, 0.6, arm.nq), lo, hi)
    data["robot"] = {k: v for k, v in data["robot"].items() if k not in ("q0_a", "q0_b")}
    data["robot"]["q0"] = q_start.tolist()
    data["simulation"]["duration"] = 20.0
    for level in data["levels"]:
        task = level["tasks"][0]
        pose = _pose(arm, q_goal, task["frame"], task["reference"])
        target: dict[str, Any] = {"translation": pose.translation.tolist(),
                                  "rotation": pin.rpy.matrixToRpy(pose.rotation).tolist()}
        if rng.uniform() < 0.5:
            axis = rng.normal(size=3)
            amplitude = rng.uniform(0.05, 0.1) * axis / np.linalg.norm(axis)
            target["sinusoid"] = {"amplitude": amplitude.tolist(),
                                  "frequency": float(rng.uniform(0.05, 0.3)), "phase": 0.0}
        task["target"] = target
    return data


def off_design(draws: int) -> dict[str, Any]:
    """Every robot x draw x projection: adaptive (seed = draw) and fixed."""
    cases: dict[str, Any] = {}
    for robot in ("baxter-dh", "baxter", "panda-pair"):
        for i in range(draws):
            data = _draw(robot, i)
            for projection in PROJECTIONS:
                data["simulation"]["projection"] = projection
                exp = experiment_from_dict(data, f"{robot}#{i}", base=HERE)
                case = {"fixed": _row(exp, "fixed"), "adaptive": _row(exp, "adaptive", i),
                        "sinusoids": [("sinusoid" in lv["tasks"][0]["target"])
                                      for lv in data["levels"]]}
                cases[f"{robot}/{i}/{projection}"] = case
                a, f = case["adaptive"], case["fixed"]
                print(f"{robot}/{i}/{projection}: adaptive conv={a['converged']} "
                      f"P={a['primary_iae']:.3g} S={a['secondary_iae']:.3g} "
                      f"scaled={a['velocity_scaled_samples']} | fixed conv={f['converged']} "
                      f"P={f['primary_iae']:.3g} S={f['secondary_iae']:.3g}", flush=True)
    return cases


SENSITIVITY = {"gain_max": (20.0, 90.0), "rate": (1e4, 1e6), "tolerance": (1e-5, 1e-3),
               "integral_time": (0.0, 0.1, 0.9), "integral_max": (0.0667, 0.6)}
"""The values tried for each parameter (the others at their defaults)."""


def sensitivity(seed_cases: dict[str, Any], seeds: int = 5) -> dict[str, Any]:
    """Each parameter alone off its default: converged runs, worst IAE ratio to fixed."""
    out: dict[str, Any] = {}
    for key, values in SENSITIVITY.items():
        for value in values:
            rows = []
            for name in FILES:
                exp = load_experiment(HERE / f"{name}.toml")
                exp.data["adaptive"] = {key: value}
                for projection in PROJECTIONS:
                    exp.data["simulation"]["projection"] = projection
                    fixed = seed_cases[f"{name}/{projection}"]["fixed"]
                    for seed in range(seeds):
                        r = _row(exp, "adaptive", seed)
                        r["primary_ratio"] = r["primary_iae"] / fixed["primary_iae"]
                        r["secondary_ratio"] = r["secondary_iae"] / fixed["secondary_iae"]
                        rows.append(r)
            out[f"{key}={value:g}"] = {
                "runs": len(rows), "converged": sum(r["converged"] for r in rows),
                "worst_primary_ratio": max(r["primary_ratio"] for r in rows),
                "worst_secondary_ratio": max(r["secondary_ratio"] for r in rows),
                "velocity_scaled_samples": max(r["velocity_scaled_samples"] for r in rows)}
            print(f"{key}={value:g}: {out[f'{key}={value:g}']}", flush=True)
    return out


STEPS = (0.02, 0.005)
"""The simulation steps [s] of the other-steps check."""


def other_steps(seeds: int = 3) -> dict[str, Any]:
    """The seed study's cases at other steps dt: adaptive (seeds 0..seeds-1) and fixed."""
    out: dict[str, Any] = {}
    for dt in STEPS:
        for name in FILES:
            exp = load_experiment(HERE / f"{name}.toml")
            exp.data["simulation"]["dt"] = dt
            for projection in PROJECTIONS:
                exp.data["simulation"]["projection"] = projection
                case = f"{name}/{projection}/dt={dt:g}"
                out[case] = {"fixed": _row(exp, "fixed"),
                             "adaptive": _stats([_row(exp, "adaptive", seed)
                                                 for seed in range(seeds)])}
                print(f"{case}: {out[case]['adaptive']}", flush=True)
    return out


def main() -> None:
    """Run both studies and write the report."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=HERE / "adaptive.json")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--draws", type=int, default=10)
    args = parser.parse_args()
    cases = seed_study(args.seeds)
    report = {"versions": versions(), "seeds": args.seeds, "draws": args.draws,
              "seed_study": cases, "off_design": off_design(args.draws),
              "sensitivity": sensitivity(cases), "other_steps": other_steps()}
    args.out.write_text(json.dumps(report, indent=1) + "\n")


if __name__ == "__main__":
    main()
