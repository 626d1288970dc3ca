"""Run functions for the sweep tests; importable by Dask workers (tests/ on their PYTHONPATH)."""

from __future__ import annotations

import os
import signal
from pathlib import Path

from pinodual.study.sweep import RunSpec, run_point

MARKER_ENV = "PINODUAL_TEST_MARKER"
DIE_AT = 2
"""The run whose worker kills itself, once."""
STOP_AT = 3
"""The run at which :func:`interrupt_at_stop` presses Ctrl-C (runs 0..2 are finished)."""


def die_once(spec: RunSpec) -> dict:
    """run_point, but the first process to reach run DIE_AT kills itself (SIGKILL) first.

    The marker file (path in $PINODUAL_TEST_MARKER) records the dead process's id,
    so that exactly one death happens and the retry runs normally.
    """
    marker = Path(os.environ[MARKER_ENV])
    if spec.index == DIE_AT:
        try:
            fd = os.open(marker, os.O_WRONLY | os.O_CREAT | os.O_EXCL)
        except FileExistsError:
            pass
        else:
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            os.kill(os.getpid(), signal.SIGKILL)
    return run_point(spec)


def interrupt_at_stop(spec: RunSpec) -> dict:
    """run_point, but Ctrl-C (SIGINT to this process) when run STOP_AT starts."""
    if spec.index == STOP_AT:
        os.kill(os.getpid(), signal.SIGINT)
    return run_point(spec)
