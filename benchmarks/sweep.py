"""Sweep throughput: runs per second and simulated steps per second against the workers.

Runs one sweep file (default ``experiments/variants.toml``: 168 runs of 2000 or
3000 steps) serially in this process (``--workers 0``) and on local Dask
clusters of N worker processes, into temporary folders, and reports for each:
the wall time of ``run_sweep`` (cluster start-up, the runs, the summary and the
figures), runs / s and simulated steps / s over that time, the same two rates
over the runs alone (from the first run handed out to the last one finished),
and after the first result (which also pays for the workers' imports and
compiled-kernel loading). Each configuration is run ``--repeats`` times, the fastest kept
(the machine may be shared). Every run is also checked to give the same
``runs.csv`` as the first one.

    python benchmarks/sweep.py [--sweep FILE] [--workers 0 1 2] [--repeats 3] [--json FILE]
"""

from __future__ import annotations

import argparse
import csv
import json
import tempfile
import time
from pathlib import Path

from pinodual.study.parallel import Cluster
from pinodual.study.results import versions
from pinodual.study.sweep import load_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[1]


def measure(sweep_file: Path, workers: int, folder: Path) -> tuple[dict, bytes]:
    sweep = load_sweep(sweep_file)
    marks: dict[str, float] = {}

    def progress(done: int, total: int) -> None:
        now = time.perf_counter()
        marks.setdefault("first", now)  # the first call comes before the first run
        if done == 1:
            marks["first_result"] = now
        marks["last"] = now

    out = folder / f"workers-{workers}"
    start = time.perf_counter()
    run_sweep(sweep, out, Cluster(workers=workers), progress=progress)
    wall = time.perf_counter() - start
    with (out / "runs.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    steps = sum(int(r["samples"]) - 1 for r in rows if r["samples"])
    runs_time = marks["last"] - marks["first"]
    steady = marks["last"] - marks["first_result"]
    return {"workers": workers, "runs": len(rows), "steps": steps, "wall_s": wall,
            "runs_per_s": len(rows) / wall, "steps_per_s": steps / wall,
            "runs_only_s": runs_time, "runs_per_s_runs_only": len(rows) / runs_time,
            "steps_per_s_runs_only": steps / runs_time,
            "runs_per_s_after_first": (len(rows) - 1) / steady,
            "steps_per_s_after_first": steps * (len(rows) - 1) / len(rows) / steady,
            }, (out / "runs.csv").read_bytes()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sweep", type=Path, default=ROOT / "experiments" / "variants.toml")
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    results = []
    reference = None
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.workers:
            best = None
            for k in range(args.repeats):
                row, text = measure(args.sweep, n, Path(tmp) / str(k))
                reference = reference or text
                row["same_rows_as_first"] = text == reference
                if best is None or row["wall_s"] < best["wall_s"]:
                    best = row
                best["same_rows_as_first"] &= row["same_rows_as_first"]
            row = best
            row["repeats"] = args.repeats
            results.append(row)
            print(f"workers {n}: {row['runs']} runs, {row['steps']} steps in "
                  f"{row['wall_s']:.1f} s: {row['runs_per_s']:.2f} runs/s, "
                  f"{row['steps_per_s']:.0f} steps/s "
                  f"(runs alone {row['runs_only_s']:.1f} s: {row['runs_per_s_runs_only']:.2f} "
                  f"runs/s, {row['steps_per_s_runs_only']:.0f} steps/s; after the first "
                  f"{row['runs_per_s_after_first']:.2f} runs/s); "
                  f"same rows: {row['same_rows_as_first']}", flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps({"sweep": str(args.sweep.relative_to(ROOT))
                                         if args.sweep.is_relative_to(ROOT) else str(args.sweep),
                                         "results": results, "versions": versions()},
                                        indent=1) + "\n")


if __name__ == "__main__":
    main()
