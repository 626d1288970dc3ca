"""A meshcat server in a child process, started by :func:`pinodual.viz.show`.

As a script it runs meshcat's ZMQ/websocket bridge and prints one JSON line
``{"zmq_url": ..., "web_url": ...}``. Every socket listens on 127.0.0.1 unless
``--host`` names another address: that address is then used by the HTTP and
websocket server only, and the ZMQ command socket (through which the scene is
driven) stays on 127.0.0.1.

The child exits with its parent: on Linux the kernel sends it SIGTERM when the
parent dies (``prctl(PR_SET_PDEATHSIG)``), and on every system a watchdog
thread ends it once its parent process is gone.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from typing import IO, Any

from pinodual.exceptions import VisualizationError

__all__ = ["HOST", "MeshcatServer", "check_host", "port_in_use", "start_server"]

HOST = "127.0.0.1"
"""The address every server socket listens on by default (loopback only)."""

_START_TIMEOUT = 30.0  # [s]
_WATCHDOG_PERIOD = 0.25  # [s]
_PR_SET_PDEATHSIG = 1


@dataclass
class MeshcatServer:
    """A running meshcat server child process."""

    process: subprocess.Popen[str]
    zmq_url: str
    web_url: str

    def stop(self) -> None:
        """Terminate the server."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def check_host(host: str) -> str:
    """``host`` if it is an IPv4 or IPv6 address literal.

    Raises:
        VisualizationError: It is not (host names are not resolved on purpose).

    """
    try:
        return str(ipaddress.ip_address(host))
    except ValueError:
        raise VisualizationError(
            f"host must be an IP address such as 127.0.0.1 or 0.0.0.0, got {host!r}") from None


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def port_in_use(port: int, host: str = HOST) -> bool:
    """True if TCP ``port`` on address ``host`` cannot be bound."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return True
    return False


def start_server(port: int | None = None, host: str = HOST) -> MeshcatServer:
    """Start the server child and wait until it reports its URLs.

    Args:
        port: Web port; ``None`` for the first free one from 7000.
        host: Address the web (HTTP and websocket) server listens on; the
            default 127.0.0.1 keeps the viewer on this machine. Any other
            address exposes the viewer to the networks it is on.

    Raises:
        VisualizationError: The host or port is invalid or in use, or meshcat
            does not start within 30 s.

    """
    host = check_host(host)
    if port is not None:
        if isinstance(port, bool) or not isinstance(port, int) or not 1024 <= port <= 65535:
            raise VisualizationError(f"port must be between 1024 and 65535, got {port}")
        if port_in_use(port, host):
            raise VisualizationError(f"port {port} on {host} is already in use")
    cmd = [sys.executable, "-m", "pinodual.viz._meshcat_server", "--host", host,
           "--parent-pid", str(os.getpid())]
    if port is not None:
        cmd += ["--port", str(port)]
    errors = tempfile.TemporaryFile(mode="w+")
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=errors, text=True,
                                stdin=subprocess.DEVNULL)
    except OSError as exc:
        errors.close()
        raise VisualizationError(f"cannot start the meshcat server ({exc.strerror})") from None
    assert proc.stdout is not None
    if sys.platform == "win32":  # select() takes only sockets there
        line = proc.stdout.readline()
    else:
        ready, _, _ = select.select([proc.stdout], [], [], _START_TIMEOUT)
        line = proc.stdout.readline() if ready else ""
    try:
        info = json.loads(line)
        server = MeshcatServer(proc, str(info["zmq_url"]), str(info["web_url"]))
    except (ValueError, KeyError, TypeError):
        proc.kill()
        proc.wait()
        raise VisualizationError(
            f"the meshcat server did not start ({_last_line(errors, line)})") from None
    finally:
        errors.close()
    return server


def _last_line(errors: IO[str], line: str) -> str:
    errors.seek(0)
    text = errors.read().strip() or line.strip()
    return text.splitlines()[-1] if text else "no output"


def _die_with_parent(parent: int) -> None:
    """End this process when process ``parent`` ends (see the module docstring)."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl
            pass

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(0)
            time.sleep(_WATCHDOG_PERIOD)

    if os.getppid() != parent:  # the parent died before the guard was set
        os._exit(0)
    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def _bridge(host: str, port: int | None) -> Any:
    """The meshcat bridge with its ZMQ socket on 127.0.0.1 and its web server on ``host``."""
    import tornado.web
    from meshcat.servers.zmqserver import (
        VIEWER_HTML,
        VIEWER_ROOT,
        StaticFileHandlerNoCache,
        WebSocketHandler,
        ZMQWebSocketBridge,
    )

    class _AddressApplication(tornado.web.Application):
        """A tornado application whose ``listen`` binds one address, not all of them."""

        address = host

        def listen(self, port: int, address: str | None = None, **kwargs: Any) -> Any:
            return super().listen(port, address=self.address, **kwargs)

    class _Bridge(ZMQWebSocketBridge):
        def make_app(self) -> tornado.web.Application:  # meshcat's routes, on one address
            return _AddressApplication([
                (r"/static/(.*)", StaticFileHandlerNoCache,
                 {"path": VIEWER_ROOT, "default_filename": VIEWER_HTML}),
                (r"/", WebSocketHandler, {"bridge": self}),
            ])

    bridge = _Bridge(host=HOST, port=port)
    bridge.web_url = f"http://{_url_host(host)}:{bridge.fileserver_port}/static/"
    return bridge


def main() -> None:
    """Run the bridge in this process (the child side of :func:`start_server`)."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--port", type=int, default=None)
    parser.add_argument("--host", default=HOST)
    parser.add_argument("--parent-pid", type=int, default=None)
    args = parser.parse_args()
    if args.parent_pid is not None:
        _die_with_parent(args.parent_pid)
    bridge = _bridge(check_host(args.host), args.port)
    print(json.dumps({"zmq_url": bridge.zmq_url, "web_url": bridge.web_url}), flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
