"""Figures of a run and of the study (matplotlib, no display needed).

Every axis is labelled with its quantity and unit: translation errors in
metres, rotation errors in radians, time in seconds.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from pinodual.control.simulate import Result
from pinodual.io import atomic_write_bytes

__all__ = ["plot_comparison", "plot_run", "plot_weights"]

_AXES = ("x", "y", "z")
_TASKS = (("R", "primary e_R (frame {2})"), ("k", "secondary e_k (frame {1})"))


def _save(fig: plt.Figure, path: str | Path) -> None:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def plot_run(result: Result, title: str, path: str | Path) -> None:
    """Each component of the primary and secondary errors against time (Figs. 4-7)."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for row, (name, label) in enumerate(_TASKS):
        e = result.errors[name]
        for col, (cols, unit, part) in enumerate(((slice(0, 3), "m", "translation"),
                                                  (slice(3, 6), "rad", "rotation"))):
            ax = axes[row, col]
            for i, axis in enumerate(_AXES):
                ax.plot(result.t, e[:, cols][:, i], label=f"{part} {axis}", lw=1.2)
            ax.axhline(0.0, color="0.6", lw=0.6)
            ax.set_ylabel(f"{label}\n{part} error [{unit}]")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8, loc="upper right")
    for ax in axes[1]:
        ax.set_xlabel("time t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)


def plot_comparison(results: Mapping[str, Result], title: str, path: str | Path) -> None:
    """Translation and rotation error norms of several controllers on one experiment."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for label, res in results.items():
        for row, (name, task) in enumerate(_TASKS):
            e = res.errors[name]
            for col, (cols, unit, part) in enumerate(((slice(0, 3), "m", "translation"),
                                                      (slice(3, 6), "rad", "rotation"))):
                n = np.linalg.norm(e[:, cols], axis=1)
                axes[row, col].semilogy(res.t, np.maximum(n, 1e-12), label=label, lw=1.2)
                axes[row, col].set_ylabel(f"{task}\n|{part} error| [{unit}]")
    for ax in axes.flat:
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("time t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)


def plot_weights(result: Result, title: str, path: str | Path) -> None:
    """NI-PID normalised weights omega_m = w_m / sum|w| over time, per task and input."""
    names = [n for n, _ in _TASKS if n in result.weights]
    fig, axes = plt.subplots(len(names), 3, figsize=(12, 3.2 * len(names)), sharex=True,
                             squeeze=False)
    comp = ("x", "y", "z", "rx", "ry", "rz")
    inputs = ("omega_1 (integral, y1)", "omega_2 (proportional, y2)",
              "omega_3 (derivative, y3)")
    for row, name in enumerate(names):
        w = result.weights[name]
        norm = np.abs(w).sum(axis=2, keepdims=True)
        omega = w / np.where(norm > 0, norm, 1.0)
        for m in range(3):
            ax = axes[row, m]
            for j in range(w.shape[1]):
                ax.plot(result.t, omega[:, j, m], lw=1.0, label=comp[j])
            ax.set_title(f"task {name}: {inputs[m]}", fontsize=9)
            ax.set_ylabel("normalised weight [-]")
            ax.grid(alpha=0.3)
        axes[row, 0].legend(fontsize=7, ncol=2)
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)
