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
  When the cluster itself goes away (the connection to its scheduler is lost,
  or no worker has been connected for :data:`NO_WORKERS_TIMEOUT_S` seconds),
  :func:`run_tasks` raises :class:`ClusterLost`, one line, after handing every
  finished result to its ``on_result``.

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
from concurrent.futures import CancelledError
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from typing import Any, TypeVar

from pinodual._validate import shown
from pinodual.exceptions import ConfigError, PinodualError

__all__ = ["DEFAULT_RETRIES", "MAX_WORKERS", "NO_WORKERS_TIMEOUT_S", "Cluster", "ClusterLost",
           "connect", "default_workers", "probe_scheduler", "run_tasks", "scheduler_address"]

T = TypeVar("T")
R = TypeVar("R")

DEFAULT_RETRIES = 2
"""Times a task that raised is submitted again before the error is reported."""
MAX_WORKERS = 256
"""Most worker processes of a local Dask cluster (``--workers``)."""
_CONNECT_TIMEOUT_S = 10.0
"""Seconds a scheduler has to accept the connection and send its handshake."""
_HANDSHAKE_BYTES = 1 << 16  # a Dask handshake is about 60 bytes
NO_WORKERS_TIMEOUT_S = 60.0
"""Seconds a Dask cluster may have no worker while tasks wait before :class:`ClusterLost`."""
_POLL_S = 1.0
"""Seconds between two looks at the cluster while no task finishes."""
_CLOSE_TIMEOUT_S = 10.0
"""Seconds closing a client may take (its scheduler may be gone)."""
_CLOSED = "the connection to its scheduler closed"


class ClusterLost(PinodualError, RuntimeError):
    """The Dask cluster went away while tasks ran (scheduler lost, or no worker left).

    Attributes:
        done: Tasks whose results were handed to ``on_result`` before it happened.
        total: Tasks that were to run.
    """

    def __init__(self, message: str, done: int = 0, total: int = 0) -> None:
        super().__init__(message)
        self.done = done
        self.total = total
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
def _quiet_dask() -> Iterator[None]:
    """Keep Dask's own log lines (a lost scheduler's tracebacks) off stderr for a while."""
    names = ["distributed", *(n for n in list(logging.root.manager.loggerDict)
                              if n.startswith("distributed."))]
    loggers = [logging.getLogger(n) for n in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


@contextmanager
def connect(cluster: Cluster, timeout: float = _CONNECT_TIMEOUT_S) -> Iterator[Any]:
    """Open ``cluster``: yields a ``distributed.Client``, or None for serial runs.

    A local cluster is started here and shut down on exit (also on errors and
    Ctrl-C); a client of an existing cluster is closed, the cluster left running.
    While the client is open Dask's own log lines are not shown: a cluster that
    goes away is one :class:`ClusterLost` from :func:`run_tasks` instead.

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

    with _quiet_dask(), dask.config.set({"distributed.scheduler.allowed-failures": 3,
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
            with suppress(Exception):  # a scheduler that is gone: nothing to close
                client.close(timeout=_CLOSE_TIMEOUT_S)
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
    from distributed import wait

    total = len(todo)
    finished = 0
    where = _address(client)

    def lost(reason: str) -> ClusterLost:
        return ClusterLost(f"the Dask cluster at {where} was lost ({reason}) after {finished} "
                           f"of {total} runs", finished, total)

    if window is None:
        try:
            threads = sum(client.nthreads().values()) or 1
        except Exception as exc:  # the scheduler went away since connect()
            raise lost(_reason(exc)) from None
        window = max(64, 4 * threads)
    pending = iter(todo)
    futures: dict[Any, int] = {}

    def submit_next() -> None:
        i = next(pending, None)
        if i is None:
            return
        if on_start is not None:
            on_start(i)
        try:
            future = client.submit(fn, tasks[i], retries=retries, pure=False)
        except Exception as exc:  # a closed client
            raise lost(_reason(exc)) from None
        futures[future] = i

    gone = False
    try:
        for _ in range(window):
            submit_next()
        no_workers_since: float | None = None
        while futures:
            try:
                with client.as_current():  # wait() takes the current client
                    ready = wait(list(futures), timeout=_POLL_S,
                                 return_when="FIRST_COMPLETED").done
            except TimeoutError:
                ready = set()
            except CancelledError:  # Dask cancels every future when its scheduler is lost
                raise lost(_CLOSED) from None
            except Exception as exc:  # a closed client
                raise lost(_reason(exc)) from None
            if not ready:
                no_workers_since = _check_workers(client, no_workers_since, lost)
                continue
            for future in sorted(ready, key=futures.__getitem__):
                i = futures.pop(future)
                results[i] = _result(future, i, lost)
                future.release()
                finished += 1
                if on_result is not None:
                    on_result(i, results[i])
                submit_next()
    except ClusterLost:
        gone = True
        raise
    finally:
        if not gone:  # a lost scheduler cannot cancel anything
            for future in futures:
                with suppress(Exception):
                    future.cancel()
    return [results[i] for i in range(len(tasks))]


def _address(client: Any) -> str:
    """The scheduler address of a ``distributed.Client``, for messages."""
    try:
        return str(client.scheduler.address)
    except Exception:  # pragma: no cover - a client always has one
        return "its scheduler"


def _reason(exc: BaseException) -> str:
    """One short phrase for an exception raised by Dask's client.

    A closed or refused connection (the scheduler went away while a result was
    being fetched) is :data:`_CLOSED`, whichever step of the fetch it broke.
    """
    from distributed.comm.core import CommClosedError

    if isinstance(exc, (CommClosedError, OSError)):
        return _CLOSED
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}"[:160] if text else type(exc).__name__


def _result(future: Any, index: int, lost: Callable[[str], ClusterLost]) -> Any:
    """A finished future's result; the task's own exception is raised as it is.

    Raises:
        ClusterLost: The future was cancelled (the client lost its scheduler),
            its result could not be fetched, or its workers died too often.
    """
    from distributed import KilledWorker

    status = future.status
    if status == "error":
        try:
            error = future.exception()
        except Exception as exc:
            raise lost(_reason(exc)) from None
        if isinstance(error, KilledWorker):
            raise lost(f"the workers of run {index} died too often") from None
        return future.result()  # raises the task's exception
    if status != "finished":
        raise lost(_CLOSED)
    try:
        return future.result()
    except CancelledError:
        raise lost(_CLOSED) from None
    except Exception as exc:  # the scheduler or the worker went away while fetching it
        raise lost(_reason(exc)) from None


def _check_workers(client: Any, since: float | None,
                   lost: Callable[[str], ClusterLost]) -> float | None:
    """When the cluster has had no worker since (monotonic time); ClusterLost past the limit."""
    if client.status in ("closing", "closed"):
        raise lost("its client was closed")
    try:
        count = len(client.nthreads(callback_timeout=10 * _POLL_S))
    except Exception:  # no answer: counts as no worker
        count = 0
    if count:
        return None
    now = time.monotonic()
    if since is None:
        return now
    if now - since > NO_WORKERS_TIMEOUT_S:
        raise lost(f"no worker was connected for {NO_WORKERS_TIMEOUT_S:g} s")
    return since
