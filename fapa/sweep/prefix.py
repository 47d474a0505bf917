"""Sweep runs that share the ticks before their push: computed once, in a forked process.

The runs of a sweep that differ only in their push (its magnitude, over a
bisection; its direction, over the cases of one scene, plant and mode) are
the same tick for tick until the push starts. A worker server
(:func:`fapa.sweep.workers.serve`, a process of one thread) runs those ticks
once in a forked child, the *prefix*, which stops before the push and forks
again for each run: that grandchild sets the run's pushes
(:meth:`fapa.run.Session.set_pushes`), runs to the end and sends its summary
back. It continues the very state a run from t = 0 reaches, so its summary is
that run's, wall times aside (``tests/test_sweep_prefix.py`` compares them);
a template run that a push makes infeasible within a few ticks then costs a
few ticks instead of 4.5 s of walking.

Only where fork is safe: on Linux (a child dies with its parent through
``PR_SET_PDEATHSIG``, so a killed worker leaves nothing behind), in a process
that enables it (:data:`ENABLED`; Dask workers run tasks in threads and do
not), for runs without a recording or a summary file. Elsewhere every run
starts at t = 0.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import multiprocessing.connection
import os
import signal
import sys
from collections import OrderedDict
from dataclasses import replace
from typing import Any

from fapa.run import RunConfig, Session, resolve_robot, run
from fapa.sim.push import Push

ENABLED = False
"""Share prefixes in this process (set by the worker servers)."""
KEEP = 4
"""Prefix processes kept per worker (the least recently used one goes first)."""
_PR_SET_PDEATHSIG = 1


def run_summary(config: RunConfig) -> dict[str, Any]:
    """The summary of ``config``'s run, continued from a shared prefix where possible."""
    if not (ENABLED and shareable(config)):
        return run(config).summary
    key = (replace(config, pushes=()), prefix_ticks(config))
    prefix = _PREFIXES.pop(key, None)
    if prefix is None or not prefix.alive():
        prefix = _Prefix.fork(*key)
    _PREFIXES[key] = prefix  # most recently used last
    while len(_PREFIXES) > KEEP:
        _PREFIXES.popitem(last=False)[1].close()
    return prefix.run(config.pushes)


def shareable(config: RunConfig) -> bool:
    """Whether a run can continue from a prefix: pushed, nothing written, fork on Linux."""
    return (
        bool(config.pushes)
        and config.rrd is None
        and config.connect is None
        and config.summary is None
        and sys.platform.startswith("linux")
    )


def prefix_ticks(config: RunConfig) -> int:
    """Ticks before the first push starts (the ticks the runs of other pushes share)."""
    from fapa.mpc import MpcParams

    dt = MpcParams.for_robot(resolve_robot(config)).dt
    return math.floor(min(p.t for p in config.pushes) / dt + 1e-9)


class _Prefix:
    """A forked process stopped before the push, serving the runs of its key."""

    def __init__(self, pid: int, conn: multiprocessing.connection.Connection) -> None:
        self.pid, self.conn = pid, conn

    @classmethod
    def fork(cls, config: RunConfig, ticks: int) -> _Prefix:
        ours, theirs = multiprocessing.Pipe()
        pid = os.fork()
        if pid == 0:  # the prefix process
            ours.close()
            _die_with_parent()
            code = 0
            try:
                _serve(theirs, config, ticks)
            except BaseException:
                code = 1
            os._exit(code)
        theirs.close()
        return cls(pid, ours)

    def alive(self) -> bool:
        with contextlib.suppress(ChildProcessError):
            done, _ = os.waitpid(self.pid, os.WNOHANG)
            return done == 0
        return False

    def run(self, pushes: tuple[Push, ...]) -> dict[str, Any]:
        """The summary of the run with these pushes (raises what the run raised)."""
        try:
            self.conn.send(pushes)
            kind, value = self.conn.recv()
        except (EOFError, OSError) as exc:
            self.close()
            raise RuntimeError("the prefix process of the run died") from exc
        if kind == "raise":
            raise value
        return value

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.send(None)
        self.conn.close()
        with contextlib.suppress(ChildProcessError):
            os.waitpid(self.pid, 0)


_PREFIXES: OrderedDict[tuple[RunConfig, int], _Prefix] = OrderedDict()


def _die_with_parent() -> None:
    """Have the kernel kill this process when its parent dies (Linux)."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)


def _serve(conn: multiprocessing.connection.Connection, config: RunConfig, ticks: int) -> None:
    """The prefix process: run the shared ticks, then one forked continuation per request."""
    session: Session | None = None
    failure: BaseException | None = None
    try:
        session = Session.start(config)
        session.advance(ticks)
    except BaseException as exc:  # what a run from t = 0 raises: raised for every request
        session, failure = None, exc
    while True:
        pushes = conn.recv()
        if pushes is None:
            return
        if session is None:
            conn.send(("raise", failure))
            continue
        conn.send(_continue(session, pushes))


def _continue(session: Session, pushes: tuple[Push, ...]) -> tuple[str, Any]:
    """("ok", summary) of the session continued with ``pushes`` in a forked child."""
    ours, theirs = multiprocessing.Pipe(duplex=False)
    pid = os.fork()
    if pid == 0:  # the run's process
        ours.close()
        _die_with_parent()
        try:
            try:
                session.set_pushes(pushes)
                session.advance()
                out: tuple[str, Any] = ("ok", session.finish().summary)
            except BaseException as exc:
                out = ("raise", exc)
            try:
                theirs.send(out)
            except BaseException as exc:  # an answer that does not pickle
                theirs.send(("raise", RuntimeError(f"{type(exc).__name__}: {exc}")))
        finally:
            os._exit(0)  # never back into the prefix's loop
    theirs.close()
    try:
        out = ours.recv()
    except EOFError:
        out = ("raise", RuntimeError("the process of the run died"))
    ours.close()
    os.waitpid(pid, 0)
    return out
