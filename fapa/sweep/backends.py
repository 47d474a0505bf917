"""Where the runs of a sweep execute: a local pool of worker servers, or a Dask cluster.

A backend is a context manager giving ``submit(task) → Future`` of a result
dict. On Dask each worker keeps its own server processes (a worker plugin).
"""

from __future__ import annotations

import contextlib
import socket
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from fapa.errors import InputError
from fapa.sweep.workers import ServerPool, Task

_PLUGIN_NAME = "fapa-sweep-servers"


def _dask_plugin() -> Any:
    """A Dask worker plugin holding each worker's server processes.

    The class is made here so that importing :mod:`fapa.sweep` (every worker
    server does) does not import distributed.
    """
    from distributed.diagnostics.plugin import WorkerPlugin

    class SweepServers(WorkerPlugin):  # type: ignore[misc]  # distributed ships no type hints
        idempotent = False

        def setup(self, worker: Any) -> None:
            self.pool = ServerPool()

        def teardown(self, worker: Any) -> None:
            self.pool.close()

    return SweepServers()


def _dask_execute(task: Task) -> dict[str, Any]:
    """The Dask task: run on one of this worker's server processes."""
    from distributed import get_worker

    plugin: Any = get_worker().plugins[_PLUGIN_NAME]
    return plugin.pool.execute(task)  # type: ignore[no-any-return]  # the plugin is untyped (Any)


@contextlib.contextmanager
def local_backend(workers: int, out: Path) -> Iterator[Callable[[Task], Future[Any]]]:
    """``workers`` local server processes, their log output appended to ``out/workers.log``."""
    logf = open(out / "workers.log", "ab")  # closed below
    pool = ServerPool(logf)
    executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="fapa-sweep")
    try:
        yield lambda task: executor.submit(pool.execute, task)
    finally:
        executor.shutdown(wait=False, cancel_futures=True)
        pool.close()
        executor.shutdown(wait=True)
        logf.close()


SCHEMES = ("tcp", "tls")
"""Schemes of a scheduler address."""


def check_address(address: str) -> tuple[str, int]:
    """(host, port) of a scheduler address ``[tcp://|tls://]HOST:PORT``.

    Raises:
        InputError: another scheme, no host or a port outside 1..65535.
    """
    text = address if "://" in address else f"tcp://{address}"
    try:
        parts = urlsplit(text)
        port = parts.port
    except ValueError as exc:
        raise InputError(f"--scheduler {address!r}: {exc}") from exc
    if parts.scheme not in SCHEMES or not parts.hostname or port is None or not 1 <= port:
        raise InputError(
            f"--scheduler {address!r}: expected tcp://HOST:PORT (or tls://) with a port in 1..65535"
        )
    if parts.path not in ("", "/") or parts.query:
        raise InputError(f"--scheduler {address!r}: expected tcp://HOST:PORT, nothing after it")
    return parts.hostname, port


def probe_scheduler(address: str, timeout: float) -> None:
    """Refuse a malformed address, or one where nothing accepts a TCP connection.

    Raises:
        InputError: see :func:`check_address`; or no connection within min(timeout, 5) s.
    """
    host, port = check_address(address)
    try:
        socket.create_connection((host, port), timeout=min(timeout, 5.0)).close()
    except OSError as exc:
        raise InputError(
            f"cannot connect to the Dask scheduler at {address!r}: {exc.strerror or exc}"
        ) from exc


async def _identity(address: str, timeout: float) -> Any:
    """What the service at ``address`` says it is (Dask's ``identity`` operation)."""
    import asyncio

    from distributed.comm import connect

    comm = await connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await asyncio.wait_for(comm.read(), timeout)
    finally:
        comm.abort()


def _check_scheduler(address: str, timeout: float) -> None:
    """Refuse a service that is not a Dask scheduler, within ``timeout`` [s] whatever it does.

    Asked in a thread of its own: a service that is not a Dask scheduler can
    make Dask wait past its timeout or fail oddly (a garbage frame length).

    Raises:
        InputError: no Dask scheduler answered.
    """
    import asyncio
    import threading

    probe_scheduler(address, timeout)
    box: dict[str, Any] = {}

    def ask() -> None:
        try:
            box["identity"] = asyncio.run(asyncio.wait_for(_identity(address, timeout), timeout))
        except BaseException as exc:  # MemoryError on a garbage frame, OSError, TimeoutError...
            box["error"] = exc

    thread = threading.Thread(target=ask, daemon=True, name="fapa-dask-identity")
    thread.start()
    thread.join(timeout + 5.0)
    identity = box.get("identity")
    if isinstance(identity, dict) and identity.get("type") == "Scheduler":
        return
    why = box.get("error")
    if why is not None:
        reason = f"{type(why).__name__}: {why}" if str(why) else type(why).__name__
    elif "identity" in box:
        reason = "it answered, but not as a Dask scheduler"
    else:
        reason = f"no answer in {timeout:g} s"
    raise InputError(f"no Dask scheduler answered at {address!r} ({reason})")


@contextlib.contextmanager
def dask_backend(address: str, timeout: float = 30.0) -> Iterator[Callable[[Task], Future[Any]]]:
    """The workers of the Dask cluster whose scheduler is at ``address``.

    Args:
        address: ``tcp://HOST:PORT``.
        timeout: time allowed to connect, and again to find a worker [s].

    Raises:
        InputError: a malformed address, no Dask scheduler answering within
            ``timeout``, or a cluster without workers.
    """
    from distributed import Client

    _check_scheduler(address, timeout)
    try:
        client = Client(address, timeout=f"{timeout}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from exc
    executor: Executor | None = None
    try:
        try:
            client.wait_for_workers(1, timeout=timeout)
        except TimeoutError as exc:
            raise InputError(
                f"the Dask cluster at {address!r} has no workers (waited {timeout:g} s)"
            ) from exc
        client.register_plugin(_dask_plugin(), name=_PLUGIN_NAME)
        executor = client.get_executor(pure=False)
        ex = executor
        yield lambda task: ex.submit(_dask_execute, task)
    finally:
        if executor is not None:
            executor.shutdown(wait=False)
        with contextlib.suppress(Exception):
            client.unregister_worker_plugin(_PLUGIN_NAME)
        client.close()
