"""Worker server processes: each runs one sweep run at a time and is killed when it overruns.

A server (``python -c "from fapa.sweep.workers import serve; serve()"``, one
BLAS/OpenMP thread, started once and reused) reads length-prefixed pickled
frames on stdin and answers on stdout, so that a run that hangs past its time
limit is killed (outcome ``timeout``) and a run that raises or kills its
process is recorded (outcome ``error``) while the sweep goes on.
"""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from typing import IO, Any

from fapa.sweep.outcomes import RUN_OUTCOMES

log = logging.getLogger(__name__)

_START_TIMEOUT = 120.0  # [s] for a worker process to load a run (imports), not part of the limit
_THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


@dataclass(frozen=True)
class Task:
    """One run for a worker: the pickled (runner, config), where to import from, the limit."""

    run_id: str
    payload: bytes
    sys_path: tuple[str, ...]
    time_limit: float


_HEADER = struct.Struct("<Q")


def _write_frame(f: IO[bytes], obj: object) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    f.write(_HEADER.pack(len(data)) + data)
    f.flush()


def _read_exact(fd: int, n: int, deadline: float | None) -> bytes | None:
    """n bytes from fd; None when the deadline passes; EOFError at the end of the stream."""
    buf = bytearray()
    while len(buf) < n:
        if deadline is not None:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return None
            ready, _, _ = select.select([fd], [], [], remaining)
            if not ready:
                return None
        chunk = os.read(fd, n - len(buf))
        if not chunk:
            raise EOFError("end of stream")
        buf += chunk
    return bytes(buf)


def _read_frame(fd: int, deadline: float | None) -> Any:
    """One frame (unpickled); None on timeout."""
    head = _read_exact(fd, _HEADER.size, deadline)
    if head is None:
        return None
    (n,) = _HEADER.unpack(head)
    body = _read_exact(fd, n, deadline)
    if body is None:
        return None
    return pickle.loads(body)


def _worker_env() -> dict[str, str]:
    env = dict(os.environ)
    for var in _THREAD_VARS:  # read by BLAS/OpenMP when they load: set before numpy starts
        env[var] = "1"
    return env


def _watch_parent(ppid: int) -> None:
    while True:
        time.sleep(1.0)
        if os.getppid() != ppid:  # the sweep is gone: do not outlive it
            os._exit(3)


def serve() -> None:
    """Entry point of a worker server process (started by :class:`RunServer`).

    Reads frames (sys.path, pickled (runner, config)) on stdin, answers on
    stdout: ``("ack",)`` once the run is loaded, then ``("ok", summary, wall)``
    or ``("error", reason, wall)``. Anything the run prints goes to stderr.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the sweep's to handle
    proto_in = os.dup(0)
    proto_out = os.fdopen(os.dup(1), "wb")
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    os.dup2(2, 1)
    logging.basicConfig(
        level=logging.WARNING,
        stream=sys.stderr,
        format=f"%(asctime)s worker pid {os.getpid()} %(levelname)s %(name)s: %(message)s",
    )
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    import fapa.run  # noqa: F401  (loaded once, before the first run is timed)
    from fapa.sweep import prefix

    prefix.ENABLED = True  # one thread here (the watcher only sleeps): fork is safe

    while True:
        try:
            frame = _read_frame(proto_in, None)
        except EOFError:
            return
        paths, payload = frame
        sys.path[:] = list(dict.fromkeys([*paths, *sys.path]))
        try:
            runner, config = pickle.loads(payload)
        except BaseException as exc:
            _write_frame(proto_out, ("ack",))
            reason = f"could not load the run: {type(exc).__name__}: {exc}"
            _write_frame(proto_out, ("error", reason, 0.0))
            continue
        _write_frame(proto_out, ("ack",))
        t0 = time.perf_counter()
        try:
            summary = runner(config)
            msg: tuple[Any, ...] = ("ok", summary, time.perf_counter() - t0)
            pickle.dumps(msg)
        except BaseException as exc:
            log.error("run failed:\n%s", traceback.format_exc())
            msg = ("error", f"{type(exc).__name__}: {exc}", time.perf_counter() - t0)
        _write_frame(proto_out, msg)


def _result(
    outcome: str, reason: str, wall: float, worker: str, summary: Any = None
) -> dict[str, Any]:
    return {
        "outcome": outcome,
        "reason": reason,
        "summary": summary,
        "wall_time_s": wall,
        "worker": worker,
    }


def _exit_text(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


class RunServer:
    """A worker server process: runs one run at a time, killed when it overruns."""

    def __init__(self, stderr: IO[Any] | None) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "from fapa.sweep.workers import serve; serve()"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=stderr,
            env=_worker_env(),
            close_fds=True,
        )
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self._in = self.proc.stdin
        self._out = self.proc.stdout.fileno()
        self.alive = True

    @property
    def name(self) -> str:
        return f"pid {self.proc.pid}"

    def kill(self) -> None:
        self.alive = False
        with contextlib.suppress(OSError):
            self.proc.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=10.0)
        for f in (self.proc.stdin, self.proc.stdout):
            with contextlib.suppress(OSError):
                if f is not None:
                    f.close()

    def close(self) -> None:
        """Ask the process to exit (end of its input); kill it if it does not."""
        self.alive = False
        with contextlib.suppress(OSError):
            self._in.close()
        try:
            self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.kill()
        with contextlib.suppress(OSError):
            if self.proc.stdout is not None:
                self.proc.stdout.close()

    def _killed(self, outcome: str, reason: str, wall: float) -> dict[str, Any]:
        """Kill the process; the result of the run it could not finish (wall time [s])."""
        self.kill()
        return _result(outcome, reason, wall, self.name)

    def call(self, task: Task) -> dict[str, Any]:
        """Run a task; a result dict whatever happens to the run."""
        t0 = time.monotonic()
        try:
            _write_frame(self._in, (task.sys_path, task.payload))
            ack = _read_frame(self._out, time.monotonic() + _START_TIMEOUT)
            if ack is None:
                return self._killed(
                    "error",
                    f"the worker process did not load the run within {_START_TIMEOUT:g} s",
                    time.monotonic() - t0,
                )
            t0 = time.monotonic()
            msg = _read_frame(self._out, t0 + task.time_limit)
        except (EOFError, OSError, pickle.UnpicklingError):
            wall = time.monotonic() - t0
            try:
                code: int | None = self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                code = None
            return self._killed(
                "error", f"the worker process died during the run ({_exit_text(code)})", wall
            )
        if msg is None:
            return self._killed(
                "timeout",
                f"no result within the time limit of {task.time_limit:g} s; the run was killed",
                time.monotonic() - t0,
            )
        if msg[0] == "ok":
            summary = msg[1]
            outcome = summary.get("outcome") if isinstance(summary, dict) else None
            if outcome not in RUN_OUTCOMES:
                return _result(
                    "error",
                    f"the runner returned no valid outcome: {summary!r:.200}",
                    msg[2],
                    self.name,
                )
            return _result(str(outcome), str(summary.get("reason", "")), msg[2], self.name, summary)
        return _result("error", str(msg[1]), msg[2], self.name)


class ServerPool:
    """Worker servers shared by the threads of one process; one run per server at a time."""

    def __init__(self, stderr: IO[Any] | None = None) -> None:
        self._stderr = stderr
        self._idle: list[RunServer] = []
        self._busy: set[RunServer] = set()
        self._lock = threading.Lock()
        self._closed = False

    def execute(self, task: Task) -> dict[str, Any]:
        with self._lock:
            if self._closed:
                raise RuntimeError("the worker pool is closed")
            server = self._idle.pop() if self._idle else RunServer(self._stderr)
            self._busy.add(server)
        try:
            return server.call(task)
        finally:
            with self._lock:
                self._busy.discard(server)
                if server.alive and not self._closed:
                    self._idle.append(server)
                elif server.alive:
                    server.close()

    def close(self) -> None:
        """Stop every server: idle ones exit, busy ones are killed."""
        with self._lock:
            self._closed = True
            idle, busy = list(self._idle), list(self._busy)
            self._idle.clear()
        for s in busy:
            s.kill()
        for s in idle:
            s.close()
