"""Sub-commands of ``pinodual`` beyond ``urdf``: run, reproduce, view, animate."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from pinodual.exceptions import ConfigError

__all__ = ["register"]


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def register(sub: Any) -> None:
    """Add the sub-commands to ``sub`` (an argparse sub-parser action)."""
    from pinodual.study.experiments import GAINS

    p = sub.add_parser("run", help="run one experiment with one controller")
    p.add_argument("config", type=Path, metavar="CONFIG.toml", help="experiment file")
    p.add_argument("--gains", choices=GAINS, required=True, help="controller")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="results folder")
    p.add_argument("--seed", type=_positive_int, default=None,
                   help="NI-PID weight seed (overrides the file's)")
    p.add_argument("--duration", type=_positive_float, default=None,
                   help="override the simulated time [s]")
    p.set_defaults(handler=_cmd_run)

    p = sub.add_parser("reproduce", help="re-run the paper's study (the main job)")
    p.add_argument("--out", type=Path, default=Path("results"), metavar="DIR",
                   help="results folder (default results/)")
    p.add_argument("--experiments", type=Path, default=None, metavar="DIR",
                   help="folder with constant.toml and sinusoidal.toml (default: shipped ones)")
    p.add_argument("--seeds", type=_positive_int, default=20,
                   help="NI-PID initialisations in the seed study (default 20)")
    p.add_argument("--duration", type=_positive_float, default=None,
                   help="override the simulated time of every run [s] (quick checks)")
    p.add_argument("--no-animation", action="store_true", help="skip animation.html")
    p.set_defaults(handler=_cmd_reproduce)

    p = sub.add_parser("view", help="live meshcat viewer (127.0.0.1) of q0 or of a run")
    p.add_argument("config", type=Path, nargs="?", default=None, metavar="CONFIG.toml")
    p.add_argument("--gains", choices=GAINS, default=None, help="controller of the run")
    p.add_argument("--port", type=int, default=None, help="web port (default: first free)")
    p.add_argument("--loop", action="store_true", help="replay the run until Ctrl-C")
    p.set_defaults(handler=_cmd_view)

    p = sub.add_parser("animate", help="record a run folder as a self-contained HTML file")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="folder with timeseries.csv")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.html")
    p.add_argument("--fps", type=_positive_float, default=30.0, help="frames per second")
    p.set_defaults(handler=_cmd_animate)


def _cmd_run(args: argparse.Namespace) -> int:
    from pinodual.study.experiments import load_experiment, run_experiment
    from pinodual.study.results import write_run

    exp = load_experiment(args.config)
    exp.resolved(args.gains, args.seed)  # validate before any work
    result, cfg = run_experiment(exp, args.gains, seed=args.seed, duration=args.duration)
    metrics = write_run(args.out, result, cfg)
    p, s = metrics["primary"], metrics["secondary"]
    print(f"wrote {args.out}: primary final {p['final_translation']:.3g} m / "
          f"{p['final_rotation']:.3g} rad, secondary final {s['final_translation']:.3g} m / "
          f"{s['final_rotation']:.3g} rad")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    import time

    from tqdm import tqdm

    from pinodual.study.reproduce import reproduce

    start = time.perf_counter()
    # A bar on a terminal; one line per run otherwise (logs, CI).
    bar = tqdm(total=1, unit="run", file=sys.stderr, disable=not sys.stderr.isatty(),
               leave=False, dynamic_ncols=True)

    def say(msg: str, done: int, total: int) -> None:
        if bar.disable:
            print(f"[{time.perf_counter() - start:6.1f} s] {done}/{total} {msg}",
                  file=sys.stderr, flush=True)
            return
        bar.total = total
        bar.n = done
        bar.set_description(msg)
        bar.refresh()

    try:
        summary = reproduce(args.out, args.experiments, duration=args.duration,
                            seeds=args.seeds, animate=not args.no_animation, progress=say)
    finally:
        bar.close()
    for name, m in summary["runs"].items():
        print(f"{name:26s} converged={'yes' if m['converged'] else 'no ':3s} "
              f"primary {m['primary']['final_translation']:.2e} m  "
              f"secondary {m['secondary']['final_translation']:.2e} m")
    for case, s in summary["seed_study"].items():
        print(f"seed study {case:22s} converged {s['converged']}/{s['runs']}")
    print(f"wrote {args.out}/summary.md ({time.perf_counter() - start:.1f} s)")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from pinodual.viz import show

    if args.config is None:
        if args.gains is not None:
            raise ConfigError("--gains needs a CONFIG.toml")
        from pinodual.study.experiments import load_experiment, make_arm
        from pinodual.study.reproduce import default_experiment_dir

        # the arms as the study places them (experiment 1's model section)
        study = load_experiment(default_experiment_dir() / "constant.toml")
        show(make_arm(study.data), port=args.port)
        return 0
    if args.gains is None:
        raise ConfigError("give --gains fixed|nipid|nipid-scaled with a CONFIG.toml")
    import numpy as np

    from pinodual.study.experiments import load_experiment, make_arm, run_experiment
    from pinodual.viz import targets_from_errors

    exp = load_experiment(args.config)
    result, cfg = run_experiment(exp, args.gains)
    arm = make_arm(cfg)
    prim, sec = targets_from_errors(arm, result.q, result.errors["R"], result.errors["k"])
    show(arm, np.asarray(result.t), result.q, prim, sec, port=args.port, loop=args.loop)
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    from pinodual.viz import record_run

    out: Path = args.out
    if out.exists() and out.is_dir():
        raise ConfigError(f"--out {out} is a directory")
    if not out.parent.is_dir():
        raise ConfigError(f"--out {out}: folder {out.parent} does not exist")
    if not Path(args.run_dir).is_dir():
        raise ConfigError(f"{args.run_dir}: not a folder")
    duration = record_run(args.run_dir, out, fps=args.fps)
    print(f"wrote {out} ({duration:.1f} s clip)")
    return 0
