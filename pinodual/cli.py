"""The ``pinodual`` command line (also ``python -m pinodual``).

Every failure the user can cause (bad files, flags, targets, unwritable
paths) ends with one line ``pinodual: error: ...`` on stderr and exit status 2,
and leaves no output file behind.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from pinodual.exceptions import PinodualError

__all__ = ["main"]

EXIT_USAGE = 2


class _UsageError(Exception):
    """Raised by the parser instead of printing usage and exiting."""


class _Terminated(BaseException):
    """Raised from the SIGTERM handler so that clean-up code runs."""


def _on_sigterm(signum: int, frame: object) -> None:
    from pinodual.io import mark_interrupted

    mark_interrupted()
    raise _Terminated()


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise _UsageError(message)


def _floats3(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def _add_placement_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--offset", nargs=3, type=_floats3, metavar=("X", "Y", "Z"),
                   default=None, help="arm B's base position in the world [m] (default 0 0.5 0)")
    p.add_argument("--rpy", nargs=3, type=_floats3, metavar=("R", "P", "Y"), default=None,
                   help="arm B's base roll-pitch-yaw in the world [rad] (default 0 0 0)")
    p.add_argument("--a-offset", nargs=3, type=_floats3, metavar=("X", "Y", "Z"), default=None,
                   help="arm A's base position in the world [m] (default 0 0 0)")
    p.add_argument("--a-rpy", nargs=3, type=_floats3, metavar=("R", "P", "Y"), default=None,
                   help="arm A's base roll-pitch-yaw in the world [rad] (default 0 0 0)")


def _build_parser() -> _Parser:
    parser = _Parser(
        prog="pinodual",
        description="Dual-arm models, relative Jacobians and NI-PID task-priority control.",
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("urdf", help="generate a (dual-)arm URDF from a DH table")
    p.add_argument("--dh", type=Path, default=None, metavar="FILE.toml",
                   help="DH table in TOML (default: the paper's Table 1, Baxter)")
    _add_placement_flags(p)
    p.add_argument("--single", action="store_true", help="one arm only (a_ names)")
    p.add_argument("--out", type=Path, default=Path("urdf/dual_baxter.urdf"), metavar="PATH",
                   help="output file (default urdf/dual_baxter.urdf)")
    p.set_defaults(handler=_cmd_urdf)

    from pinodual import commands

    commands.register(sub)
    return parser


def _cmd_urdf(args: argparse.Namespace) -> int:
    from pinodual.exceptions import ConfigError
    from pinodual.models.dh import DHTable, baxter_table
    from pinodual.models.urdf import PAPER_B_OFFSET, dual_arm_urdf, single_arm_urdf, write_urdf

    table = DHTable.from_toml(args.dh) if args.dh is not None else baxter_table()
    a_offset = args.a_offset or (0.0, 0.0, 0.0)
    a_rpy = args.a_rpy or (0.0, 0.0, 0.0)
    if args.single:
        if args.offset is not None or args.rpy is not None:
            raise ConfigError("--offset/--rpy place arm B and cannot be used with --single")
        text = single_arm_urdf(table, a_offset=a_offset, a_rpy=a_rpy)
    else:
        text = dual_arm_urdf(
            table,
            offset=args.offset or PAPER_B_OFFSET,
            rpy=args.rpy or (0.0, 0.0, 0.0),
            a_offset=a_offset,
            a_rpy=a_rpy,
        )
    out: Path = args.out
    if out.exists() and out.is_dir():
        raise ConfigError(f"--out {out} is a directory")
    write_urdf(text, out)
    print(f"wrote {out}")
    return 0


def _fail(message: str) -> int:
    line = " ".join(str(message).split())
    print(f"pinodual: error: {line}", file=sys.stderr)
    return EXIT_USAGE


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    import signal

    try:
        signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not in the main thread
        pass
    try:
        parser = _build_parser()
        args = parser.parse_args(list(argv) if argv is not None else None)
        if args.version:
            from pinodual import __version__

            print(__version__)
            return 0
        if args.command is None:
            parser.print_help()
            return EXIT_USAGE
        return int(args.handler(args))
    except _UsageError as exc:
        return _fail(str(exc))
    except PinodualError as exc:
        from pinodual.io import interrupted

        if interrupted():
            print("pinodual: terminated", file=sys.stderr)
            return 143
        return _fail(str(exc))
    except KeyboardInterrupt:
        print("pinodual: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        print("pinodual: terminated", file=sys.stderr)
        return 143
    except BrokenPipeError:
        return 1
