"""A meshcat server bound to 127.0.0.1, run in a child process by :func:`pinodual.viz.show`.

As a script it starts meshcat's ZMQ/websocket bridge on the loopback interface
(on ``--port`` if given) and prints one JSON line ``{"zmq_url": ..., "web_url": ...}``.
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import time
from dataclasses import dataclass

from pinodual.exceptions import VisualizationError

__all__ = ["MeshcatServer", "start_server"]

HOST = "127.0.0.1"
_START_TIMEOUT = 30.0  # [s]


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


def port_in_use(port: int) -> bool:
    """True if a TCP port on 127.0.0.1 cannot be bound."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((HOST, port))
        except OSError:
            return True
    return False


def start_server(port: int | None = None) -> MeshcatServer:
    """Start the server and wait until it reports its URLs.

    Raises:
        VisualizationError: The port is invalid or in use, or meshcat does not start.
    """
    if port is not None:
        if not 1024 <= port <= 65535:
            raise VisualizationError(f"port must be between 1024 and 65535, got {port}")
        if port_in_use(port):
            raise VisualizationError(f"port {port} on {HOST} is already in use")
    cmd = [sys.executable, "-m", "pinodual.viz._meshcat_server"]
    if port is not None:
        cmd += ["--port", str(port)]
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    except OSError as exc:
        raise VisualizationError(f"cannot start the meshcat server ({exc.strerror})") from None
    deadline = time.monotonic() + _START_TIMEOUT
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line or time.monotonic() > deadline:
        err = proc.stderr.read() if proc.stderr is not None and proc.poll() is not None else ""
        proc.kill()
        last = err.strip().splitlines()[-1] if err.strip() else "no output"
        raise VisualizationError(f"the meshcat server did not start ({last})")
    try:
        info = json.loads(line)
        return MeshcatServer(proc, str(info["zmq_url"]), str(info["web_url"]))
    except (ValueError, KeyError):
        proc.kill()
        raise VisualizationError(f"the meshcat server did not start ({line.strip()})") from None


def main() -> None:
    """Run the bridge in this process (the child side of :func:`start_server`)."""
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    parser = argparse.ArgumentParser()
    parser.add_argument("--port", type=int, default=None)
    args = parser.parse_args()
    bridge = ZMQWebSocketBridge(host=HOST, port=args.port)
    print(json.dumps({"zmq_url": bridge.zmq_url, "web_url": bridge.web_url}), flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
