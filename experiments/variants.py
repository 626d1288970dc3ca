"""What the documented changes achieve, over 20 seeds.

The controllers of the study under the Siciliano-Slotine projection, next to
the paper's projection; and the scaled NI-PID started from proportional-dominant
weights instead of random ones.

Run:  python experiments/variants.py [--out experiments/variants.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from pinodual.study.experiments import load_experiment, run_experiment
from pinodual.study.results import result_metrics, versions

HERE = Path(__file__).parent
PD_INIT = [0.1, 0.8, 0.1]
"""A proportional-dominant initialisation [w1, w2, w3] instead of uniform draws."""


def main() -> None:
    """Run every case and write the report."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=HERE / "variants.json")
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    report: dict = {"versions": versions(), "seeds": args.seeds, "cases": {}}
    for name in ("constant", "sinusoidal"):
        exp = load_experiment(HERE / f"{name}.toml")
        for projection in ("paper", "siciliano"):
            exp.data["simulation"]["projection"] = projection
            for variant in ("fixed", "nipid", "nipid-scaled", "nipid-scaled-pd-init"):
                gains = "nipid-scaled" if variant == "nipid-scaled-pd-init" else variant
                scaled = exp.data["nipid_scaled"]
                scaled.pop("initial_weights", None)
                if variant == "nipid-scaled-pd-init":
                    scaled["initial_weights"] = PD_INIT
                # a deterministic initialisation needs one run; the random ones all seeds
                seeds = [None] if variant in ("fixed", "nipid-scaled-pd-init") else list(
                    range(args.seeds))
                rows = []
                for seed in seeds:
                    result, _ = run_experiment(exp, gains, seed=seed)
                    m = result_metrics(result)
                    rows.append({"seed": seed, "converged": m["converged"],
                                 "primary": m["primary"], "secondary": m["secondary"],
                                 "max_joint_speed": m["max_joint_speed"]})
                case = f"{name}/{projection}/{variant}"
                sec = np.array([r["secondary"]["iae_translation"] for r in rows])
                pri = np.array([r["primary"]["final_translation"] for r in rows])
                report["cases"][case] = {
                    "runs": len(rows),
                    "converged": sum(r["converged"] for r in rows),
                    "secondary_iae_translation": {"median": float(np.median(sec)),
                                                  "worst": float(sec.max())},
                    "primary_final_translation": {"median": float(np.median(pri)),
                                                  "worst": float(pri.max())},
                    "rows": rows,
                }
                c = report["cases"][case]
                print(f"{case:36s} converged {c['converged']:2d}/{c['runs']:2d}  "
                      f"secondary IAE median {c['secondary_iae_translation']['median']:.3g} "
                      f"worst {c['secondary_iae_translation']['worst']:.3g}", flush=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
