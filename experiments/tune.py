"""Gain search behind the values in constant.toml and sinusoidal.toml.

Every controller gets the same documented search, so that the comparison is
fair: a grid over its parameters, each point run on both experiments (NI-PID:
over seeds 0-4, scored by the median), scored by the secondary task's
integral absolute translation error summed over both experiments, subject to

- the primary translation error below 1 mm over the last 10 % of experiment 1;
- every commanded joint speed within the arm's velocity limit (1.5 rad/s for
  joints 1-4, 4.0 rad/s for joints 5-7) in both experiments, i.e. the run never
  needed the simulator's velocity scaling.

Run:  python experiments/tune.py [--out experiments/tuning.json]
Writes the whole grid with its scores and the selected point of each controller.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

from pinodual.study.experiments import load_experiment, run_experiment
from pinodual.study.results import result_metrics, versions

HERE = Path(__file__).parent
SEEDS = range(5)

GRIDS = {
    "fixed": [dict(K1=a, K2=b) for a, b in itertools.product([0.5, 1, 2, 3, 5, 8], repeat=2)],
    "nipid": [dict(gain=k, eta_i=e, eta_p=e, eta_d=e)
              for k, e in itertools.product([0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0],
                                            [0.0, 0.01, 0.1, 1.0, 10.0])],
    "nipid-scaled": [dict(gain=k, eta_i=e, eta_p=e, eta_d=e, u_max=u)
                     for k, e, u in itertools.product([1.0, 2.0, 3.0, 5.0],
                                                      [0.0, 1.0, 10.0, 100.0],
                                                      [0.25, 0.5, 1.0])],
}


def _score(experiments, gains, params):
    section = {"fixed": "fixed", "nipid": "nipid", "nipid-scaled": "nipid_scaled"}[gains]
    seeds = [None] if gains == "fixed" else list(SEEDS)
    per_seed = []
    feasible_all = True
    for seed in seeds:
        total, feasible = 0.0, True
        for exp in experiments:
            if gains == "fixed":  # K1, K2: the gains K of the primary and secondary task
                for level, key in enumerate(("K1", "K2")):
                    exp.data["levels"][level]["tasks"][0]["K"] = params[key]
            else:
                exp.data[section].update(params)
            result, _ = run_experiment(exp, gains, seed=seed)
            m = result_metrics(result)
            total += m["secondary"]["iae_translation"]
            speed_ok = not bool(result.velocity_scaled.any())
            feasible &= speed_ok and not m["diverged"]
            if exp.name == "constant":
                tail = max(1, result.t.size // 10)
                e_tail = np.linalg.norm(result.errors["R"][-tail:, :3], axis=1).max()
                feasible &= bool(e_tail < 1e-3)
        per_seed.append(total)
        feasible_all &= feasible
    return float(np.median(per_seed)), feasible_all


def main() -> None:
    """Run every grid and write the report."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=HERE / "tuning.json")
    args = parser.parse_args()
    experiments = [load_experiment(HERE / f"{n}.toml") for n in ("constant", "sinusoidal")]
    report: dict = {"criterion": __doc__.split("Run:")[0].strip(), "versions": versions()}
    for gains, grid in GRIDS.items():
        rows = []
        for params in grid:
            score, feasible = _score(experiments, gains, params)
            rows.append({"params": params, "score": score, "feasible": feasible})
            print(gains, params, f"{score:.4g}", "feasible" if feasible else "infeasible",
                  flush=True)
        ok = [r for r in rows if r["feasible"]]
        best = min(ok or rows, key=lambda r: r["score"])
        report[gains] = {"grid": rows, "selected": best, "any_feasible": bool(ok)}
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
