"""Run many independent tasks, in this process or on a Dask cluster, with ordered results.

One engine serves ``pinodual sweep`` and the seed study of ``pinodual reproduce``:

- :class:`Cluster` says where the tasks run: ``Cluster()`` (``workers=0``) in
  this process, one after the other; ``Cluster(workers=N)`` on a local Dask
  cluster of N worker processes with one thread each, whose scheduler, workers
  and nannies listen on 127.0.0.1 only and which has no dashboard;
  ``Cluster(scheduler="tcp://HOST:PORT")`` on an existing Dask cluster.
- :func:`connect` opens the cluster (a :class:`distributed.Client`, or None for
  serial runs) before anything is written, so a wrong address is a one-line
  :class:`~pinodual.ConfigError`.
- :func:`run_tasks` calls a plain top-level function on every task and returns
  the results in task order, whatever the order in which they finish; tasks
  whose results are already known (a resumed sweep) are skipped. A task whose
  worker dies is run again on another worker (Dask's scheduler re-runs the
  tasks of a lost worker up to ``distributed.scheduler.allowed-failures``
  times, 3 by default), and a task that raises is retried ``retries`` times.

The numbers do not depend on where a task ran: every task is a deterministic
function of its arguments (seeds included), so a serial run and a run on any
number of workers give the same results, bit for bit.
"""

from __future__ import annotations

import logging
import os
import re
import socket
import struct
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, TypeVar

from pinodual._validate import shown
from pinodual.exceptions import ConfigError

__all__ = ["DEFAULT_RETRIES", "MAX_WORKERS", "Cluster", "connect", "default_workers",
           "probe_scheduler", "run_tasks", "scheduler_address"]

T = TypeVar("T")
R = TypeVar("R")

DEFAULT_RETRIES = 2
"""Times a task that raised is submitted again before the error is reported."""
MAX_WORKERS = 256
"""Most worker processes of a local Dask cluster (``--workers``)."""
_CONNECT_TIMEOUT_S = 10.0
"""Seconds a scheduler has to accept the connection and send its handshake."""
_HANDSHAKE_BYTES = 1 << 16  # a Dask handshake is about 60 bytes
_ADDRESS = re.compile(r"^tcp://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):(\d{1,5})$")


def default_workers() -> int:
    """The number of cores this process may use (the default of ``--workers``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def scheduler_address(text: str) -> str:
    """Check a Dask scheduler address ``tcp://HOST:PORT``; return it.

    Raises:
        ConfigError: Not of that form, or the port is outside 1..65535.
    """
    match = _ADDRESS.match(text.strip())
    if match is None or not 1 <= int(match.group(2)) <= 65535:
        raise ConfigError(f"--scheduler must be tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786), "
                          f"got {text!r}")
    return text.strip()


def _recv_exactly(sock: socket.socket, n: int, deadline: float) -> bytes:
    data = b""
    while len(data) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionResetError
        data += chunk
    return data


def probe_scheduler(address: str, timeout: float = _CONNECT_TIMEOUT_S) -> None:
    """Check that a Dask scheduler answers at ``address`` before a client is made.

    A Dask scheduler sends its handshake (one small msgpack frame with the
    peer's Python version and pickle protocol) as soon as it accepts a
    connection. This opens a plain TCP connection, waits at most ``timeout``
    seconds in all for that handshake and reads at most
    :data:`_HANDSHAKE_BYTES` bytes, so a closed port, a silent server, an
    HTTP server or a peer that sends garbage is told apart in bounded time.

    Raises:
        ConfigError: One line naming the address and what was found.
    """
    import msgpack

    address = scheduler_address(address)
    host, port = address[len("tcp://"):].rsplit(":", 1)
    host = host.strip("[]")
    deadline = time.monotonic() + timeout
    try:
        sock = socket.create_connection((host, int(port)), timeout=timeout)
    except OSError as exc:
        from pinodual.io import os_reason

        reason = "timed out" if isinstance(exc, TimeoutError) else os_reason(exc)
        raise ConfigError(f"cannot connect to {address}: {reason}") from None
    not_dask = f"{address} is not a Dask scheduler (its first message is not a Dask handshake)"
    try:
        with sock:
            (total,) = struct.unpack("<Q", _recv_exactly(sock, 8, deadline))
            if not 16 <= total <= _HANDSHAKE_BYTES:
                raise ConfigError(not_dask)
            body = _recv_exactly(sock, total, deadline)
    except TimeoutError:
        raise ConfigError(f"no Dask scheduler answered at {address} within {timeout:g} s "
                          "(the peer accepted the connection but sent no handshake)") from None
    except OSError as exc:
        from pinodual.io import os_reason

        raise ConfigError(f"{address} closed the connection before a Dask handshake "
                          f"({os_reason(exc)})") from None
    (frames,) = struct.unpack("<Q", body[:8])
    if not 1 <= frames <= 16 or len(body) < 8 + 8 * frames:
        raise ConfigError(not_dask)
    sizes = struct.unpack(f"<{frames}Q", body[8:8 + 8 * frames])
    if sum(sizes) != len(body) - 8 - 8 * frames:
        raise ConfigError(not_dask)
    try:
        info = msgpack.unpackb(body[8 + 8 * frames:8 + 8 * frames + sizes[0]], raw=False,
                               strict_map_key=False)
    except Exception:  # msgpack raises several kinds for garbage
        raise ConfigError(not_dask) from None
    if not isinstance(info, dict) or "python" not in info:
        raise ConfigError(not_dask)


@dataclass(frozen=True)
class Cluster:
    """Where tasks run.

    Attributes:
        workers: Worker processes of a local Dask cluster (one thread each);
            0 runs every task in this process, one after the other.
        scheduler: Address ``tcp://HOST:PORT`` of an existing Dask scheduler
            (then ``workers`` must be 0).
    """

    workers: int = 0
    scheduler: str | None = None

    def __post_init__(self) -> None:
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) \
                or self.workers < 0:
            raise ConfigError(f"workers must be an integer >= 0, got {shown(self.workers)}")
        if self.workers > MAX_WORKERS:
            raise ConfigError(f"workers must be at most {MAX_WORKERS}, got "
                              f"{shown(self.workers)}")
        if self.scheduler is not None:
            scheduler_address(self.scheduler)
            if self.workers:
                raise ConfigError("give --workers or --scheduler, not both")

    @property
    def serial(self) -> bool:
        """True when the tasks run in this process."""
        return self.workers == 0 and self.scheduler is None

    def describe(self) -> str:
        """``"serial"``, ``"2 local workers"`` or the scheduler's address."""
        if self.scheduler is not None:
            return f"scheduler {self.scheduler}"
        if self.workers:
            return f"{self.workers} local worker{'s' if self.workers > 1 else ''}"
        return "serial"


@contextmanager
def connect(cluster: Cluster, timeout: float = _CONNECT_TIMEOUT_S) -> Iterator[Any]:
    """Open ``cluster``: yields a ``distributed.Client``, or None for serial runs.

    A local cluster is started here and shut down on exit (also on errors and
    Ctrl-C); a client of an existing cluster is closed, the cluster left running.

    Raises:
        ConfigError: The scheduler cannot be reached within ``timeout`` [s], or
            the local cluster cannot be started (the message says why).
    """
    if cluster.serial:
        yield None
        return
    import dask
    from distributed import Client, LocalCluster

    if cluster.scheduler is not None:
        probe_scheduler(cluster.scheduler, timeout)

    with dask.config.set({"distributed.scheduler.allowed-failures": 3,
                          # the workers' statistical profiler (every 10 ms) slows
                          # the runs by 5-10 % (docs/performance.md)
                          "distributed.worker.profile.enabled": False}):
        local = None
        try:
            if cluster.scheduler is not None:
                client = Client(cluster.scheduler, timeout=f"{timeout}s",
                                set_as_default=False)
            else:
                local = LocalCluster(n_workers=cluster.workers, threads_per_worker=1,
                                     processes=True, host="127.0.0.1", scheduler_port=0,
                                     dashboard_address=None, worker_dashboard_address=None,
                                     silence_logs=logging.ERROR)
                client = Client(local, set_as_default=False)
        except Exception as exc:  # distributed raises many kinds here, none for the user
            if local is not None:
                local.close()
            where = cluster.scheduler or "the local cluster"
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise ConfigError(f"cannot connect to {where}: {reason[:200]}") from None
        try:
            yield client
        finally:
            client.close()
            if local is not None:
                local.close()


def run_tasks(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    client: Any = None,
    *,
    done: Mapping[int, R] | None = None,
    on_start: Callable[[int], None] | None = None,
    on_result: Callable[[int, R], None] | None = None,
    retries: int = DEFAULT_RETRIES,
    window: int | None = None,
) -> list[R]:
    """``[fn(task) for task in tasks]``, run serially (``client`` None) or on Dask.

    Args:
        fn: A top-level (picklable) function of one task.
        tasks: The tasks, each picklable.
        client: A ``distributed.Client`` from :func:`connect`, or None.
        done: Results already known, by task index: those tasks are not run.
        on_start: Called with a task's index just before it runs (serial) or
            is submitted (Dask).
        on_result: Called in this process with (index, result) as each task
            finishes, in the order they finish (for a journal, a progress bar).
        retries: Times a task that raised is submitted again (Dask only).
        window: Most tasks submitted at once (default: 4 per worker thread,
            at least 64), which bounds the memory the scheduler holds.

    Returns:
        The results in the order of ``tasks``.

    Raises:
        Whatever ``fn`` raised (after the retries), or
        ``distributed.KilledWorker`` when a task's workers died too often.
    """
    known = dict(done or {})
    results: dict[int, R] = {i: r for i, r in known.items() if 0 <= i < len(tasks)}
    todo = [i for i in range(len(tasks)) if i not in results]
    if client is None:
        for i in todo:
            if on_start is not None:
                on_start(i)
            results[i] = fn(tasks[i])
            if on_result is not None:
                on_result(i, results[i])
        return [results[i] for i in range(len(tasks))]
    from distributed import as_completed

    if window is None:
        threads = sum(client.nthreads().values()) or 1
        window = max(64, 4 * threads)
    pending = iter(todo)
    futures: dict[Any, int] = {}

    def submit_next() -> Any:
        i = next(pending, None)
        if i is None:
            return None
        if on_start is not None:
            on_start(i)
        future = client.submit(fn, tasks[i], retries=retries, pure=False)
        futures[future] = i
        return future

    first = [f for f in (submit_next() for _ in range(window)) if f is not None]
    queue = as_completed(first, loop=client.loop)
    try:
        for future in queue:
            i = futures.pop(future)
            results[i] = future.result()
            future.release()
            if on_result is not None:
                on_result(i, results[i])
            nxt = submit_next()
            if nxt is not None:
                queue.add(nxt)
    finally:
        for future in futures:
            future.cancel()
    return [results[i] for i in range(len(tasks))]
