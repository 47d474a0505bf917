"""Where the runs of a sweep execute: a local pool of worker servers, or a Dask cluster.

A backend is a context manager giving ``submit(task) → Future`` of a result
dict. On Dask each worker keeps its own server processes (a worker plugin).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

from fapa.errors import InputError
from fapa.sweep.workers import ServerPool, Task

_PLUGIN_NAME = "fapa-sweep-servers"


def _dask_plugin() -> Any:
    """A Dask worker plugin holding each worker's server processes.

    The class is made here so that importing :mod:`fapa.sweep` (every worker
    server does) does not import distributed.
    """
    from distributed.diagnostics.plugin import WorkerPlugin

    class SweepServers(WorkerPlugin):  # type: ignore[misc]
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
    return plugin.pool.execute(task)  # type: ignore[no-any-return]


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


@contextlib.contextmanager
def dask_backend(address: str) -> Iterator[Callable[[Task], Future[Any]]]:
    """The workers of the Dask cluster whose scheduler is at ``address``.

    Raises:
        InputError: the scheduler cannot be reached, or its cluster has no workers.
    """
    from distributed import Client

    try:
        client = Client(address, timeout="30s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from exc
    executor: Executor | None = None
    try:
        try:
            client.wait_for_workers(1, timeout=60)
        except TimeoutError as exc:
            raise InputError(f"the Dask cluster at {address!r} has no workers") from exc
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
