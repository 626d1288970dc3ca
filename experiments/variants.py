"""What the documented changes achieve, over 20 seeds.

The controllers of the study under the Siciliano-Slotine projection, next to
the paper's projection.

Run:  python experiments/variants.py [--out experiments/variants.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from pinodual.experiments import load_experiment, run_experiment
from pinodual.results import result_metrics, versions

HERE = Path(__file__).parent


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
            for gains in ("fixed", "nipid", "nipid-scaled"):
                seeds = [None] if gains == "fixed" else list(range(args.seeds))
                rows = []
                for seed in seeds:
                    result, _ = run_experiment(exp, gains, seed=seed)
                    m = result_metrics(result)
                    rows.append({"seed": seed, "converged": m["converged"],
                                 "primary": m["primary"], "secondary": m["secondary"],
                                 "max_joint_speed": m["max_joint_speed"]})
                case = f"{name}/{projection}/{gains}"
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
