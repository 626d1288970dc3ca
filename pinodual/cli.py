"""The ``pinodual`` command line (also ``python -m pinodual``).

Exit status: 0 success; 2 a usage or input error (bad files, flags, targets,
unwritable or refused output paths), reported as one line
``pinodual: error: ...`` on stderr with no output file behind; 3 a run that
diverged (its results folder is written and says so, and one line on stderr
names the time of divergence); 130 / 143 interrupted by Ctrl-C / SIGTERM.

Numeric options accept negative numbers in every form (``-1e-3``, ``-.5``),
which argparse alone would take for flags.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from pinodual._cli_common import (
    EXIT_DIVERGED,
    EXIT_OK,
    EXIT_USAGE,
    NUMERIC_TYPES,
    finite_float,
    path_arg,
    print_error,
)
from pinodual.exceptions import PinodualError

__all__ = ["EXIT_DIVERGED", "EXIT_OK", "EXIT_USAGE", "main"]

_NUMBER = re.compile(r"^-(?:(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|inf|infinity|nan)$",
                     re.IGNORECASE)


class _UsageError(Exception):
    """Raised by the parser instead of printing usage and exiting."""


class _Terminated(BaseException):
    """Raised from the SIGTERM handler so that clean-up code runs."""


def _on_sigterm(signum: int, frame: object) -> None:
    from pinodual.io import mark_interrupted

    mark_interrupted()
    raise _Terminated()


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises instead of exiting and knows its numeric options."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.numeric_options: dict[str, int] = {}
        self.option_names: set[str] = set()
        self.commands: dict[str, _Parser] = {}
        super().__init__(*args, **kwargs)  # adds -h through add_argument

    def error(self, message: str) -> NoReturn:
        raise _UsageError(message)

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action:
        action = super().add_argument(*args, **kwargs)
        self.option_names.update(action.option_strings)
        if kwargs.get("type") in NUMERIC_TYPES:
            count = action.nargs if isinstance(action.nargs, int) else 1
            self.numeric_options.update(dict.fromkeys(action.option_strings, count))
        return action

    def _resolve(self, token: str) -> str | None:
        if token in self.option_names:
            return token
        if not token.startswith("--") or "=" in token:
            return None
        matches = [o for o in self.option_names if o.startswith(token)]
        return matches[0] if len(matches) == 1 else None

    def protect_negative_numbers(self, argv: list[str]) -> list[str]:
        """Mark values of numeric options that look like negative numbers as values.

        argparse takes ``-1e-3`` for a flag; a leading blank makes it a value,
        and the numeric argument types ignore it.
        """
        out = list(argv)
        cmd = next((i for i, tok in enumerate(out) if not tok.startswith("-")), None)
        if cmd is None or out[cmd] not in self.commands:
            return out
        sub = self.commands[out[cmd]]
        i = cmd + 1
        while i < len(out):
            if out[i] == "--":
                break
            option = sub._resolve(out[i])
            if option is None or option not in sub.numeric_options:
                i += 1
                continue
            for j in range(i + 1, min(i + 1 + sub.numeric_options[option], len(out))):
                if _NUMBER.match(out[j]):
                    out[j] = " " + out[j]
                elif out[j].startswith("-"):
                    break
            i += 1 + sub.numeric_options[option]
        return out


def _add_placement_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--offset", nargs=3, type=finite_float, metavar=("X", "Y", "Z"),
                   default=None, help="arm B's base position in the world [m] (default 0 0.5 0)")
    p.add_argument("--rpy", nargs=3, type=finite_float, metavar=("R", "P", "Y"), default=None,
                   help="arm B's base roll-pitch-yaw in the world [rad] (default 0 0 0)")
    p.add_argument("--a-offset", nargs=3, type=finite_float, metavar=("X", "Y", "Z"),
                   default=None, help="arm A's base position in the world [m] (default 0 0 0)")
    p.add_argument("--a-rpy", nargs=3, type=finite_float, metavar=("R", "P", "Y"),
                   default=None,
                   help="arm A's base roll-pitch-yaw in the world [rad] (default 0 0 0)")


def _build_parser() -> _Parser:
    parser = _Parser(
        prog="pinodual",
        description="Dual-arm models, relative Jacobians and NI-PID task-priority control.",
        epilog="exit status: 0 done, 2 usage or input error, 3 a run diverged, "
               "130/143 interrupted",
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("urdf", help="generate a (dual-)arm URDF from a DH table")
    p.add_argument("--dh", type=path_arg, default=None, metavar="FILE.toml",
                   help="DH table in TOML (default: the paper's Table 1, Baxter)")
    _add_placement_flags(p)
    p.add_argument("--single", action="store_true", help="one arm only (a_ names)")
    p.add_argument("--out", type=path_arg, default="urdf/dual_baxter.urdf", metavar="FILE",
                   help="output file, replaced if it exists (default urdf/dual_baxter.urdf); "
                        "its folder must exist")
    p.set_defaults(handler=_cmd_urdf)

    from pinodual import commands

    commands.register(sub)
    parser.commands = dict(sub.choices)
    return parser


def _cmd_urdf(args: argparse.Namespace) -> int:
    from pinodual.exceptions import ConfigError
    from pinodual.io import check_output_file
    from pinodual.models.dh import DHTable, baxter_table
    from pinodual.models.urdf import PAPER_B_OFFSET, dual_arm_urdf, single_arm_urdf, write_urdf

    out = check_output_file(args.out, inputs=[args.dh] if args.dh is not None else [])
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
    write_urdf(text, out)
    print(f"wrote {out}")
    return EXIT_OK


def _fail(message: str) -> int:
    print_error(message)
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
        tokens = list(argv) if argv is not None else sys.argv[1:]
        args = parser.parse_args(parser.protect_negative_numbers(tokens))
        if args.version:
            from pinodual import __version__

            print(__version__)
            return EXIT_OK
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
