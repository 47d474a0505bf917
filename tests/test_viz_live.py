"""The live view against a real rerun server on 127.0.0.1: ``fapa run --connect`` and ``--serve``."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from fapa.errors import InputError
from fapa.viz.live import parse_address, parse_url, reachable

T = ["run", "--plant", "template", "--scene", "empty", "--adapt", "none", "--duration", "2"]


def _rerun() -> list[str]:
    from fapa.viz.live import _rerun_command

    return _rerun_command()


def _free_port() -> int:
    try:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return int(s.getsockname()[1])
    except OSError as exc:  # pragma: no cover
        pytest.skip(f"cannot bind a port on 127.0.0.1: {exc}")


def _wait(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


def _entities(rrd: Path) -> str:
    out = subprocess.run(
        [*_rerun(), "rrd", "print", str(rrd)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    return out.stdout


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_connect_streams_the_run_to_a_running_rerun_server(tmp_path):
    port = _free_port()
    got = tmp_path / "got.rrd"
    server = subprocess.Popen(
        [*_rerun(), "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port), "--save", str(got)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        _wait(lambda: reachable("127.0.0.1", port, 0.2), 30, "the rerun server")
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        r = subprocess.run(
            [sys.executable, "-m", "fapa.cli", *T, "--connect", url],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith("completed: t=2.00 s")
    finally:
        _stop(server)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["got.rrd"]  # no fapa.rrd
    text = _entities(got)
    for entity in ("/world/blocks", "/plan/candidate", "/robot/com"):
        assert entity in text


def test_serve_keeps_the_run_for_a_viewer_that_connects_after_it(tmp_path):
    port, web = _free_port(), _free_port()
    fapa = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fapa.cli",
            *T,
            "--no-rrd",
            "--serve",
            f"127.0.0.1:{port}",
            "--web-port",
            str(web),
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    client = None
    try:
        assert fapa.stdout is not None
        lines = [fapa.stdout.readline() for _ in range(3)]
        assert lines[1].startswith("completed: t=2.00 s"), lines
        assert lines[2].startswith(f"the run is served at http://127.0.0.1:{web}/"), lines
        with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10) as page:
            assert page.status == 200
        got = tmp_path / "got.rrd"
        client = subprocess.Popen(
            [
                *_rerun(),
                "--connect",
                f"rerun+http://127.0.0.1:{port}/proxy",
                "--save",
                str(got),
                "--bind",
                "127.0.0.1",
                "--port",
                str(_free_port()),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        sizes: list[int] = []

        def settled() -> bool:
            sizes.append(got.stat().st_size if got.exists() else 0)
            return len(sizes) > 10 and sizes[-1] > 10_000 and sizes[-1] == sizes[-10]

        _wait(settled, 60, "the served run to arrive")
    finally:
        if client is not None:
            _stop(client)
        _stop(fapa)
    assert fapa.returncode == 0, fapa.stderr.read() if fapa.stderr else ""
    assert not reachable("127.0.0.1", port, 0.5)  # the server went with fapa
    text = _entities(got)
    for entity in ("/world/blocks", "/plan/candidate", "/robot/com"):
        assert entity in text


@pytest.mark.parametrize(
    "url",
    [
        "http://127.0.0.1:9876/proxy",
        "rerun+http://127.0.0.1/proxy",
        "rerun+http://127.0.0.1:9876/x",
        "rerun+http://:9876/proxy",
        "rerun+http://127.0.0.1:70000/proxy",
    ],
)
def test_a_malformed_viewer_url_is_refused(url):
    with pytest.raises(InputError, match="--connect"):
        parse_url(url)


@pytest.mark.parametrize("address", ["0", "70000", "host:", ":80", "a:b"])
def test_a_malformed_serve_address_is_refused(address):
    with pytest.raises(InputError, match="--serve"):
        parse_address(address)


def test_a_serve_address_may_be_a_port():
    assert parse_address("9877") == ("0.0.0.0", 9877)
