"""A live view of a run: stream it to a rerun viewer over gRPC, or serve a web viewer for it.

``fapa run --connect [URL]`` streams to a running viewer (``rerun`` on the
desktop listens at :data:`DEFAULT_URL`). ``fapa run --serve`` starts a rerun
server (the ``rerun`` command of rerun-sdk: ``--serve-web``) that keeps the
run for viewers that connect later, from a browser or ``rerun --connect``, and
streams the run to it. Neither imports rerun.
"""

from __future__ import annotations

import contextlib
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

from fapa.errors import InputError

DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
"""Where a rerun viewer listens by default."""
SCHEMES = ("rerun", "rerun+http", "rerun+https")
"""URL schemes of a rerun gRPC endpoint."""
CONNECT_TIMEOUT = 3.0
"""Time allowed to reach a viewer or the served server's port [s]."""
SERVER_START_TIMEOUT = 30.0
"""Time allowed for the served rerun server to listen [s]."""


def parse_url(url: str) -> tuple[str, int]:
    """(host, port) of a rerun gRPC URL ``SCHEME://HOST:PORT/proxy``.

    Raises:
        InputError: another scheme, no host, a port outside 1..65535 or another path.
    """
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError as exc:
        raise InputError(f"--connect {url!r}: {exc}") from exc
    if parts.scheme not in SCHEMES:
        raise InputError(
            f"--connect {url!r}: the scheme must be one of {', '.join(SCHEMES)} "
            f"(e.g. {DEFAULT_URL})"
        )
    if not parts.hostname or port is None or not 1 <= port <= 65535:
        raise InputError(f"--connect {url!r}: expected HOST:PORT (e.g. {DEFAULT_URL})")
    if parts.path.rstrip("/") != "/proxy" or parts.query or parts.fragment:
        raise InputError(f"--connect {url!r}: the path must be /proxy (e.g. {DEFAULT_URL})")
    return parts.hostname, port


def reachable(host: str, port: int, timeout: float = CONNECT_TIMEOUT) -> bool:
    """Whether a TCP connection to host:port opens within ``timeout`` [s]."""
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def check_url(url: str) -> None:
    """Refuse a malformed URL, or one where nothing listens.

    Raises:
        InputError: see :func:`parse_url`; or no connection within :data:`CONNECT_TIMEOUT`.
    """
    host, port = parse_url(url)
    if not reachable(host, port):
        raise InputError(
            f"--connect {url!r}: no rerun viewer or server listens there "
            f"(start one with `rerun`, or `rerun --serve-grpc --port {port}`)"
        )


def parse_address(text: str, default_host: str = "0.0.0.0") -> tuple[str, int]:
    """(host, port) of ``HOST:PORT`` or ``PORT``.

    Raises:
        InputError: not that form, or a port outside 1..65535.
    """
    host, _, port_text = text.rpartition(":")
    try:
        port = int(port_text)
    except ValueError:
        port = 0
    if not 1 <= port <= 65535 or (":" in text and not host):
        raise InputError(f"--serve {text!r}: expected PORT or HOST:PORT with a port in 1..65535")
    return host or default_host, port


def _rerun_command() -> list[str]:
    """The rerun viewer binary itself (not its Python wrapper, which would outlive a stop)."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).with_name("rerun")
        if exe.is_file():
            return [str(exe)]
    except ImportError:
        pass
    return [sys.executable, "-m", "rerun_cli"]


@dataclass
class ServedViewer:
    """A rerun server process holding a run for viewers (stopped by :meth:`stop`).

    Attributes:
        url: the gRPC URL the run is streamed to.
        web_url: the web viewer's address, connected to the server.
        proc: the server process.
    """

    url: str
    web_url: str
    proc: subprocess.Popen[bytes]

    def stop(self) -> None:
        """Stop the server (its buffered run goes with it)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def serve(address: str, web_port: int) -> ServedViewer:
    """Start a rerun server with a web viewer: gRPC at ``address``, HTTP at ``web_port``.

    Args:
        address: ``HOST:PORT`` (or ``PORT``, all interfaces) of the gRPC server.
        web_port: port of the web viewer.

    Raises:
        InputError: a malformed address, a port in use, or a server that does
            not listen within :data:`SERVER_START_TIMEOUT`.
    """
    host, port = parse_address(address)
    if not 1 <= web_port <= 65535:
        raise InputError(f"--web-port: expected a port in 1..65535, got {web_port}")
    probe = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    if reachable(probe, port, 0.5):
        raise InputError(f"--serve {address!r}: port {port} is already in use")
    cmd = [
        *_rerun_command(),
        "--serve-web",
        "--bind",
        host,
        "--port",
        str(port),
        "--web-viewer-port",
        str(web_port),
    ]
    log = tempfile.TemporaryFile()
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log)
    deadline = time.monotonic() + SERVER_START_TIMEOUT
    while not reachable(probe, port, 0.5):
        if proc.poll() is not None or time.monotonic() > deadline:
            with contextlib.suppress(Exception):
                proc.kill()
                proc.wait(timeout=5.0)
            log.seek(0)
            lines = log.read().decode(errors="replace").strip().splitlines()
            raise InputError(
                f"--serve {address!r}: the rerun server did not start: "
                f"{lines[-1] if lines else 'no output'}"
            )
        time.sleep(0.1)
    log.close()
    url = f"rerun+http://{probe}:{port}/proxy"
    return ServedViewer(url=url, web_url=f"http://{probe}:{web_port}/?url={url}", proc=proc)
