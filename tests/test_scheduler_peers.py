"""``--scheduler`` to peers that are not Dask schedulers: one line, exit 2, a bounded read.

Every peer here is a thread of this process listening on 127.0.0.1; each one
stops with the test. No test bounds the time the probe takes: a peer that sends
something is probed with a timeout far beyond any machine's delay (so a loaded
machine never turns its answer into a timeout), a peer that sends nothing with a
short one, which the message names; the bytes the probe asks for are counted.
"""

import socket
import struct
import threading
import time

import pytest
from cli_util import assert_one_line, cli

from pinodual import ConfigError
from pinodual.study import parallel
from pinodual.study.parallel import Cluster, connect, probe_scheduler

GUARD_S = 120.0
"""Longest wait for any event (a guard against hanging, not a clock the test races)."""
NO_ANSWER = "no Dask scheduler answered at"

SWEEP = """
name = "tiny"
[set]
"simulation.duration" = 0.05
[[grid]]
name = "k"
experiments = ["constant"]
gains = ["fixed"]
[grid.parameters]
K2 = { keys = ["levels[1].tasks[0].K"], values = [1.0] }
"""


class Peer:
    """A loopback TCP server that answers every connection with ``behaviour(conn)``."""

    def __init__(self, behaviour):
        self.behaviour = behaviour
        self.stop = threading.Event()
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.sock.settimeout(0.2)
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            threading.Thread(target=self._handle, args=(conn,), daemon=True).start()

    def _handle(self, conn):
        with conn:
            try:
                self.behaviour(conn, self.stop)
            except OSError:
                pass

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.sock.close()


def _silent(conn, stop):
    stop.wait(GUARD_S)


def _garbage(conn, stop):
    conn.sendall(b"\xff" * 4096)
    stop.wait(GUARD_S)


def _http(conn, stop):
    conn.settimeout(GUARD_S)
    conn.recv(1024)  # an HTTP server waits for the request, then answers
    conn.sendall(b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n\r\n")


def _echo(conn, stop):
    conn.settimeout(0.2)
    while not stop.is_set():
        try:
            data = conn.recv(65536)
        except TimeoutError:
            continue
        if not data:
            return
        conn.sendall(data)


def _flood(conn, stop):
    chunk = b"\x00\x01" * 32768
    deadline = time.monotonic() + GUARD_S
    while not stop.is_set() and time.monotonic() < deadline:
        conn.sendall(chunk)


def _closes(conn, stop):
    pass


def _short_frame(conn, stop):
    conn.sendall(struct.pack("<Q", 40) + b"\x01")  # announces 40 bytes, sends 1, then waits
    stop.wait(GUARD_S)


def _wrong_frames(conn, stop):
    body = struct.pack("<QQ", 2, 5) + b"abcde"  # two frames announced, one length given
    conn.sendall(struct.pack("<Q", len(body)) + body)
    stop.wait(GUARD_S)


def _not_msgpack(conn, stop):
    frame = b"\xc1\xc1\xc1"  # 0xc1 is never used in msgpack
    body = struct.pack("<QQ", 1, len(frame)) + frame
    conn.sendall(struct.pack("<Q", len(body)) + body)
    stop.wait(GUARD_S)


def _msgpack_list(conn, stop):
    frame = b"\x93\x01\x02\x03"  # [1, 2, 3]: msgpack, but not a handshake
    body = struct.pack("<QQ", 1, len(frame)) + frame
    conn.sendall(struct.pack("<Q", len(body)) + body)
    stop.wait(GUARD_S)


PEERS = {
    "silent": (_silent, NO_ANSWER),
    "garbage": (_garbage, "is not a Dask scheduler"),
    "http": (_http, NO_ANSWER),
    "echo": (_echo, NO_ANSWER),
    "flood": (_flood, "is not a Dask scheduler"),
    "closes_at_once": (_closes, "closed the connection before a Dask handshake"),
    "short_frame": (_short_frame, NO_ANSWER),
    "wrong_frames": (_wrong_frames, "is not a Dask scheduler"),
    "not_msgpack": (_not_msgpack, "is not a Dask scheduler"),
    "msgpack_but_no_handshake": (_msgpack_list, "is not a Dask scheduler"),
}


def _timeout(fragment):
    """2 s for a peer that never sends a handshake (the probe waits it out), else GUARD_S."""
    return 2.0 if fragment == NO_ANSWER else GUARD_S


@pytest.fixture
def asked(monkeypatch):
    """The byte counts the probe asks the socket for, one entry a read."""
    sizes = []
    real = parallel._recv_exactly

    def counted(sock, n, deadline):
        sizes.append(n)
        return real(sock, n, deadline)

    monkeypatch.setattr(parallel, "_recv_exactly", counted)
    return sizes


@pytest.fixture
def peer(request):
    made = []

    def make(behaviour):
        made.append(Peer(behaviour))
        return made[-1]

    yield make
    for p in made:
        p.close()


@pytest.mark.parametrize("case", sorted(PEERS))
def test_a_peer_that_is_not_a_scheduler_is_one_config_error_after_a_bounded_read(
        peer, asked, case):
    behaviour, fragment = PEERS[case]
    p = peer(behaviour)
    with pytest.raises(ConfigError) as info:
        probe_scheduler(p.address, timeout=_timeout(fragment))
    message = str(info.value)
    assert fragment in message and p.address in message
    assert "\n" not in message
    if fragment == NO_ANSWER:  # it gave up at its own deadline
        assert "within 2 s" in message, message
    # the length prefix, then at most one handshake: never the flood or the echo
    assert sum(asked) <= 8 + parallel._HANDSHAKE_BYTES, asked


@pytest.mark.parametrize("case", ["silent", "garbage", "echo"])
def test_connect_refuses_before_any_client_is_made(peer, case):
    p = peer(PEERS[case][0])
    with pytest.raises(ConfigError, match=PEERS[case][1]):
        with connect(Cluster(scheduler=p.address), timeout=_timeout(PEERS[case][1])):
            raise AssertionError("connected to a peer that is not a scheduler")


def test_a_closed_port_is_refused_with_the_reason():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    with pytest.raises(ConfigError, match=r"cannot connect to .*Connection refused"):
        probe_scheduler(f"tcp://127.0.0.1:{port}", timeout=GUARD_S)


@pytest.mark.parametrize("command", ["sweep", "reproduce"])
@pytest.mark.parametrize("case", ["silent", "garbage", "http", "flood"])
def test_the_cli_gives_one_line_and_exit_2_and_writes_nothing(peer, asked, tmp_path, command,
                                                              case):
    p = peer(PEERS[case][0])
    out = tmp_path / "out"
    if command == "sweep":
        path = tmp_path / "tiny.toml"
        path.write_text(SWEEP)
        args = ["sweep", str(path), "--out", str(out), "--scheduler", p.address]
    else:
        args = ["reproduce", "--out", str(out), "--scheduler", p.address, "--duration", "0.05",
                "--seeds", "1", "--no-animation"]
    code, _, err = cli(*args)
    assert code == 2, err
    assert sum(asked) <= 8 + parallel._HANDSHAKE_BYTES, asked
    assert_one_line(err, fragment=PEERS[case][1])
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == (["tiny.toml"] if command == "sweep"
                                                          else [])


def test_a_real_scheduler_passes_the_probe():
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, host="127.0.0.1", scheduler_port=0, dashboard_address=None,
                      processes=True) as local:
        probe_scheduler(local.scheduler_address, timeout=GUARD_S)


@pytest.mark.parametrize("flags, fragment", [
    (["--seeds", "1" + "0" * 29], "seeds must be at most 10000"),
    (["--seeds", "10001"], "seeds must be at most 10000"),
    (["--workers", "1" + "0" * 23], "workers must be at most 256"),
])
def test_sizes_asked_by_flags_are_capped_before_anything_runs(tmp_path, flags, fragment):
    out = tmp_path / "out"
    code, _, err = cli("reproduce", "--out", str(out), "--duration", "0.05", *flags)
    assert code == 2
    assert_one_line(err, fragment=fragment)
    assert list(tmp_path.iterdir()) == []
