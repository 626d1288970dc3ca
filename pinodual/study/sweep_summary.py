"""The summary of a sweep: its points scored, the best ones, and figures.

A *point* is one grid's gain provider with one value of each parameter; its
runs are every experiment x seed of the grid. For each point the summary
gives the runs, how many raised an error (``errors``; such a point is never
feasible), how many converged (:mod:`pinodual.study.metrics`'s
criterion) and the fraction, per experiment the median and worst (largest)
value of the objective metric and of the primary and secondary final and IAE
translation errors [m, m s], whether every run meets the objective's
requirements (``feasible``) and the score (see :class:`~pinodual.study.sweep.Objective`:
for each seed the metric combined over the experiments, then over the seeds;
lower is better; null when a run has no value). ``best`` holds, per grid and
gain provider, the feasible point with the lowest score (or, when no point is
feasible, the lowest-scoring one, marked ``"feasible": false``).

Figures, one per grid and gain provider (``<grid>-<gains>.png``): with two
parameters or more, heat maps of the score and of the converged fraction over
the first two (each cell: the best score, and the best converged fraction,
over the other parameters' values); otherwise bars per point.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pinodual.io import atomic_write_bytes

if TYPE_CHECKING:
    from pinodual.study.sweep import Sweep

__all__ = ["STAT_METRICS", "plot_grids", "summarise", "summary_markdown"]

STAT_METRICS = ("primary.final_translation", "primary.iae_translation",
                "secondary.final_translation", "secondary.iae_translation")
"""Metrics whose median and worst value per experiment every point reports."""


def _combine(values: Sequence[float | None], how: str) -> float | None:
    if not values or any(v is None for v in values):
        return None
    arr = np.array(values, dtype=float)
    if how == "sum":
        return float(arr.sum())
    if how == "mean":
        return float(arr.mean())
    if how == "median":
        return float(np.median(arr))
    return float(arr.max())


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


def _stats(values: list[float | None]) -> dict[str, float | None]:
    vals = [v for v in values if v is not None]
    if not vals:
        return {"median": None, "worst": None}
    return {"median": float(np.median(vals)), "worst": float(max(vals))}


def summarise(sweep: Sweep, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The summary of ``rows`` (every row of ``sweep``, in grid order); see the module doc."""
    obj = sweep.objective
    groups: dict[str, list[Mapping[str, Any]]] = {}
    heads: dict[str, dict[str, Any]] = {}
    labels_of = {g.name: [label for label, _, _ in g.parameters] for g in sweep.grids}
    for row in rows:
        params = {label: row.get(label) for label in labels_of[row["grid"]]}
        key = json.dumps([row["grid"], row["gains"], params], sort_keys=True)
        if key not in groups:
            groups[key] = []
            heads[key] = {"grid": row["grid"], "gains": row["gains"], "params": params}
        groups[key].append(row)
    metrics = [obj.metric] + [m for m in STAT_METRICS if m != obj.metric]
    points = []
    for key, members in groups.items():
        by_seed: dict[str, list[float | None]] = {}
        for r in members:
            by_seed.setdefault(json.dumps(r.get("seed")), []).append(_number(r.get(obj.metric)))
        per_seed = [_combine(v, obj.experiments) for v in by_seed.values()]
        score = _combine(per_seed, obj.seeds)
        feasible = all(req.holds(r) for r in members for req in obj.require)
        converged = sum(1 for r in members if r.get("converged") is True)
        errors = sum(1 for r in members if r.get("error"))
        exps: dict[str, Any] = {}
        for r in members:
            exps.setdefault(r["experiment"], []).append(r)
        per_exp = {}
        for name, rs in exps.items():
            present = [m for m in metrics if any(m in r for r in rs)]
            per_exp[name] = {
                "runs": len(rs), "converged": sum(1 for r in rs if r.get("converged") is True),
                **{m: _stats([_number(r.get(m)) for r in rs]) for m in present}}
        points.append({**heads[key], "runs": len(members), "converged": converged,
                       "converged_fraction": converged / len(members), "errors": errors,
                       "feasible": feasible and not errors,
                       "score": score, "experiments": per_exp})
    best: dict[str, dict[str, Any]] = {}
    for i, p in enumerate(points):
        slot = best.setdefault(p["grid"], {})
        current = slot.get(p["gains"])
        if p["score"] is None:
            continue
        rank = (not p["feasible"], p["score"])
        if current is None or rank < (not current["feasible"], current["score"]):
            slot[p["gains"]] = {"point": i, "params": p["params"], "score": p["score"],
                                "feasible": p["feasible"], "converged": p["converged"],
                                "runs": p["runs"]}
    return {"sweep": sweep.name, "runs": len(rows),
            "converged": sum(1 for r in rows if r.get("converged") is True),
            "errors": sum(1 for r in rows if r.get("error")),
            "objective": {"metric": obj.metric, "experiments": obj.experiments,
                          "seeds": obj.seeds, "requirements": len(obj.require)},
            "points": points, "best": best}


def _fmt(x: Any) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float):
        return f"{x:.4g}"
    return json.dumps(x) if isinstance(x, (list, dict, str)) else str(x)


def _params_text(params: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {_fmt(v)}" for k, v in params.items()) or "(no parameters)"


def summary_markdown(sweep: Sweep, summary: Mapping[str, Any]) -> str:
    """``summary.md``: the objective, each grid and provider's best point, every point."""
    obj = summary["objective"]
    lines = [f"# pinodual sweep: {sweep.name}", ""]
    if sweep.description:
        lines += [sweep.description, ""]
    lines += [f"{summary['runs']} runs, {summary['converged']} converged, {summary['errors']} "
              "failed (see the error column of runs.csv). Score: "
              f"`{obj['metric']}`, {obj['experiments']} over the experiments, {obj['seeds']} "
              f"over the seeds (lower is better); {obj['requirements']} requirement(s) for a "
              "feasible point. Errors in m, IAE in m s.", "", "## Best points", "",
              "| grid | gains | parameters | score | feasible | converged |",
              "|---|---|---|---|---|---|"]
    for grid, per_gains in summary["best"].items():
        for gains, b in per_gains.items():
            lines.append(f"| {grid} | {gains} | {_params_text(b['params'])} | {_fmt(b['score'])}"
                         f" | {'yes' if b['feasible'] else 'no'} | {b['converged']}/{b['runs']} |")
    lines += ["", "## Every point", "",
              "| grid | gains | parameters | experiment | converged | "
              f"{obj['metric']} (median / worst) | score | feasible |",
              "|---|---|---|---|---|---|---|---|"]
    for p in summary["points"]:
        for name, e in p["experiments"].items():
            m = e.get(obj["metric"], {"median": None, "worst": None})
            lines.append(f"| {p['grid']} | {p['gains']} | {_params_text(p['params'])} | {name} | "
                         f"{e['converged']}/{e['runs']} | {_fmt(m['median'])} / "
                         f"{_fmt(m['worst'])} | {_fmt(p['score'])} | "
                         f"{'yes' if p['feasible'] else 'no'} |")
    return "\n".join(lines) + "\n"


def _save(fig: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def plot_grids(sweep: Sweep, summary: Mapping[str, Any], folder: Path) -> list[Path]:
    """Write ``<grid>-<gains>.png`` for every grid and gain provider; the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    metric = summary["objective"]["metric"]
    for grid in sweep.grids:
        labels = [label for label, _, _ in grid.parameters]
        values = {label: list(vals) for label, _, vals in grid.parameters}
        for gains in grid.gains:
            pts = [p for p in summary["points"] if p["grid"] == grid.name and p["gains"] == gains]
            if not pts:
                continue
            if len(labels) >= 2:
                fig = _heat_maps(plt, pts, labels[:2], values, metric)
            else:
                fig = _bars(plt, pts, labels, metric)
            fig.suptitle(f"{sweep.name}: grid {grid.name}, gains {gains}")
            fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.94))
            path = folder / f"{grid.name}-{gains}.png"
            _save(fig, path)
            written.append(path)
    return written


def _key(v: Any) -> str:
    return json.dumps(v, sort_keys=True)


def _tick(v: Any) -> str:
    return v if isinstance(v, str) else _fmt(v)


def _heat_maps(plt: Any, pts: list[dict[str, Any]], axes: list[str],
               values: Mapping[str, list[Any]], metric: str) -> Any:
    xs, ys = values[axes[0]], values[axes[1]]
    xi = {_key(v): i for i, v in enumerate(xs)}
    yi = {_key(v): i for i, v in enumerate(ys)}
    score = np.full((len(ys), len(xs)), np.nan)
    frac = np.full((len(ys), len(xs)), np.nan)
    feasible = np.zeros((len(ys), len(xs)), dtype=bool)
    for p in pts:
        i, j = yi[_key(p["params"][axes[1]])], xi[_key(p["params"][axes[0]])]
        if p["score"] is not None and not (score[i, j] <= p["score"]):
            score[i, j] = p["score"]
        frac[i, j] = np.nanmax([frac[i, j], p["converged_fraction"]])
        feasible[i, j] |= bool(p["feasible"])
    fig, panels = plt.subplots(1, 2, figsize=(11, 4.8))
    for ax, data, title, label, cmap in (
            (panels[0], score, "score, lower is better (x: no feasible point)", metric,
             "viridis_r"),
            (panels[1], frac, "converged fraction", "converged fraction", "viridis")):
        frac_map = cmap == "viridis"
        im = ax.imshow(np.ma.masked_invalid(data), origin="lower", aspect="auto", cmap=cmap,
                       vmin=0.0 if frac_map else None, vmax=1.0 if frac_map else None)
        fig.colorbar(im, ax=ax, label=label)
        ax.set_xticks(range(len(xs)), [_tick(v) for v in xs], rotation=45, ha="right")
        ax.set_yticks(range(len(ys)), [_tick(v) for v in ys])
        ax.set_xlabel(axes[0])
        ax.set_ylabel(axes[1])
        ax.set_title(title, fontsize=10)
        if data.size <= 144:
            lo, hi = np.nanmin(data) if np.isfinite(data).any() else 0.0, np.nanmax(
                data) if np.isfinite(data).any() else 1.0
            for (i, j), v in np.ndenumerate(data):
                if not np.isfinite(v):
                    continue
                level = (v - lo) / (hi - lo) if hi > lo else 0.5
                bright = level > 0.6 if frac_map else level < 0.4
                text = f"{v:.3g}" + ("" if frac_map or feasible[i, j] else " x")
                ax.text(j, i, text, ha="center", va="center", fontsize=7,
                        color="black" if bright else "white")
    return fig


def _bars(plt: Any, pts: list[dict[str, Any]], labels: list[str], metric: str) -> Any:
    names = [", ".join(_tick(p["params"][k]) for k in labels) or "-" for p in pts]
    x = np.arange(len(pts))
    fig, panels = plt.subplots(1, 2, figsize=(11, 4.6))
    panels[0].bar(x, [p["score"] if p["score"] is not None else np.nan for p in pts],
                  color=["tab:blue" if p["feasible"] else "tab:gray" for p in pts])
    panels[0].set_title(f"score ({metric}; gray: infeasible)")
    panels[1].bar(x, [p["converged_fraction"] for p in pts], color="tab:green")
    panels[1].set_ylim(0.0, 1.0)
    panels[1].set_title("converged fraction")
    for ax in panels:
        ax.set_xticks(x, names, rotation=45, ha="right")
        ax.set_xlabel(", ".join(labels) or "point")
    return fig
