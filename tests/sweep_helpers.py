"""Run functions for the sweep tests; importable by Dask workers (tests/ on their PYTHONPATH).

Nothing here waits on a clock to order events: a run stops the sweep itself at a
given index, or says it is ready on its stdout and then waits for the signal the
test sends once it has read that line.
"""

from __future__ import annotations

import errno
import os
import signal
import sys
import time
from pathlib import Path

from pinodual.study.sweep import RunSpec, run_point

MARKER_ENV = "PINODUAL_TEST_MARKER"
STOP_ENV = "PINODUAL_TEST_STOP_AT"
FULL_ENV = "PINODUAL_TEST_FULL_AT"
DIE_AT = 2
"""The run whose worker kills itself, once."""
STOP_AT = 3
"""The run at which :func:`wait_for_sigint` stops (runs 0..2 are finished and journaled)."""
READY = "ready"
"""The line :func:`wait_for_sigint` prints when it waits for the signal."""
_WAIT_S = 600.0
"""How long :func:`wait_for_sigint` waits before it gives up (a guard against hanging)."""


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


def wait_for_sigint(spec: RunSpec) -> dict:
    """run_point, but run STOP_AT prints READY on stdout and waits for Ctrl-C (SIGINT).

    The serial engine journals each row before it starts the next run, so when
    the line arrives runs 0..STOP_AT-1 are in the journal; the KeyboardInterrupt
    of the test's SIGINT is raised in the sleep below, whenever it comes.
    """
    if spec.index == STOP_AT:
        print(READY, flush=True)
        deadline = time.monotonic() + _WAIT_S
        while time.monotonic() < deadline:
            time.sleep(0.05)
        raise RuntimeError(f"no SIGINT arrived within {_WAIT_S} s")
    return run_point(spec)


def stop_at(spec: RunSpec) -> dict:
    """run_point, but Ctrl-C (a KeyboardInterrupt) when run $PINODUAL_TEST_STOP_AT starts."""
    if spec.index == int(os.environ[STOP_ENV]):
        raise KeyboardInterrupt
    return run_point(spec)


def sweep_child() -> None:
    """``python -c "import sweep_helpers; sweep_helpers.sweep_child()" SWEEP OUT RUN``.

    Runs ``run_sweep(load_sweep(SWEEP), OUT, run=RUN)`` with RUN a function of
    this module. SIGINT raises KeyboardInterrupt: a process started in the
    background by a non-interactive shell inherits SIGINT ignored, and Python
    keeps it so.
    """
    from pinodual.study.sweep import load_sweep, run_sweep

    signal.signal(signal.SIGINT, signal.default_int_handler)
    sweep_file, out, run = sys.argv[1:4]
    run_sweep(load_sweep(sweep_file), out, run=globals()[run])


def full_disk_child() -> None:
    """``python -c "import sweep_helpers; sweep_helpers.full_disk_child()" ARGS``: a full disk.

    Runs ``pinodual ARGS`` with one write failing.

    ``$PINODUAL_TEST_FULL_AT`` is ``journal:N`` (writing the journal's row N
    fails, rows 0..N-1 are written) or ``files`` (``fsync``, hence writing
    ``runs.csv``, fails once every row is journaled); either raises
    ``OSError(ENOSPC)``.
    """
    from pinodual.cli import main
    from pinodual.study.sweep.journal import Journal

    where = os.environ[FULL_ENV]
    full = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    if where.startswith("journal:"):
        at = int(where.split(":")[1])
        write = Journal._write

        def failing(self: Journal, text: str) -> None:
            if self.rows == at and not text.startswith('{"pinodual_sweep_journal"'):
                raise full
            write(self, text)

        Journal._write = failing  # type: ignore[method-assign]
    else:
        def no_space(fd: int) -> None:
            raise full

        os.fsync = no_space
    sys.exit(main(sys.argv[1:]))
