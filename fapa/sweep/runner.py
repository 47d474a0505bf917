"""Running a sweep: every case's runs submitted to a backend, each stored as it finishes.

Rerunning the same command into the same folder skips what is recorded
(bisections resume from their recorded runs), so a killed sweep loses at most
the runs in flight. Bisection steps of one case run one after the other;
parallelism is across cases and magnitudes.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, wait
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fapa import atomic
from fapa.checks import check_output
from fapa.errors import InputError
from fapa.sweep.backends import dask_backend, local_backend, probe_scheduler
from fapa.sweep.bisection import bisection_state
from fapa.sweep.cases import Case, expand_cases
from fapa.sweep.report import CaseResult, summarize, summary_markdown
from fapa.sweep.spec import SweepSpec
from fapa.sweep.storage import (
    locked,
    read_rows,
    remove_temporaries,
    run_row,
    versions,
    write_part,
    write_sweep_json,
)
from fapa.sweep.workers import Task

if TYPE_CHECKING:
    from fapa.run import RunConfig

log = logging.getLogger(__name__)

Submit = Callable[[Task], "Future[Any]"]


def default_runner(config: RunConfig) -> dict[str, Any]:
    """The case runner of the CLI: the run's summary, continued from the ticks before
    its push where a worker shares them (:mod:`fapa.sweep.prefix`)."""
    from fapa.sweep.prefix import run_summary

    return run_summary(config)


class CaseProgress:
    """The runs of one case: known outcomes, runs in flight (main process only)."""

    def __init__(self, case: Case, recorded: Mapping[str, Mapping[str, Any]]) -> None:
        self.case = case
        self.known: dict[float, bool] = {}
        self.in_flight: set[float] = set()
        self.stopped = False
        self.reused = 0
        if case.bisection is not None:
            while True:
                m = bisection_state(case.bisection, self.known).next
                row = recorded.get(case.run_id(m)) if m is not None else None
                if m is None or row is None:
                    break
                self.known[m] = bool(row["survived"])
                self.reused += 1
        else:
            assert case.magnitudes is not None
            for m in case.magnitudes:
                row = recorded.get(case.run_id(m))
                if row is not None:
                    self.known[m] = bool(row["survived"])
                    self.reused += 1

    def ready(self) -> list[float]:
        """Magnitudes that can be submitted now."""
        if self.stopped:
            return []
        if self.case.bisection is not None:
            m = bisection_state(self.case.bisection, self.known).next
            return [] if m is None or m in self.in_flight else [m]
        assert self.case.magnitudes is not None
        return [m for m in self.case.magnitudes if m not in self.known and m not in self.in_flight]

    def remaining(self) -> int:
        """Runs left at most (including those in flight)."""
        if self.stopped:
            return 0
        if self.case.bisection is not None:
            return bisection_state(self.case.bisection, self.known).remaining
        assert self.case.magnitudes is not None
        return sum(1 for m in self.case.magnitudes if m not in self.known)


@dataclass(frozen=True)
class SweepResult:
    """A finished (or partly finished) sweep.

    Attributes:
        out: the output folder.
        rows: every recorded run of the spec's cases.
        cases: the tolerated push per case.
        new_runs: runs made by this call.
        reused_runs: runs found recorded and skipped.
        lost_runs: runs that could not be executed (the executor failed, e.g.
            a lost Dask worker); not recorded, a rerun retries them.
        wall_time_s: wall time of the call [s].
        summary_md: the summary table (also in ``out/summary.md``).
    """

    out: Path
    rows: tuple[dict[str, Any], ...]
    cases: tuple[CaseResult, ...]
    new_runs: int
    reused_runs: int
    lost_runs: int
    wall_time_s: float
    summary_md: str


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    runner: Callable[[RunConfig], Mapping[str, Any]] = default_runner,
    progress: bool = False,
    scheduler_timeout: float = 30.0,
) -> SweepResult:
    """Run every case of a spec, resuming from what ``out`` already holds.

    Args:
        spec: the sweep.
        out: output folder (created).
        workers: local worker processes (default: the number of cores).
        scheduler: address of a Dask scheduler; runs go to its cluster instead.
        runner: the case runner, a module-level function ``RunConfig → summary``
            with at least ``outcome`` (pickled by reference into the worker processes).
        progress: show a progress bar on stderr.
        scheduler_timeout: time allowed to reach the scheduler and to find a
            worker on its cluster [s].

    Raises:
        InputError: a bad spec (before anything is written), a bad worker
            count, an output path that is a file, another sweep writing to
            ``out``, or a Dask scheduler that is malformed, unreachable or has
            no workers (before ``sweep.json`` is written).
    """
    wall0 = time.perf_counter()
    cases = expand_cases(spec)
    out = Path(out)
    if workers is not None and workers < 1:
        raise InputError(f"--workers: need at least 1 worker process, got {workers}")
    if scheduler is not None:
        probe_scheduler(scheduler, scheduler_timeout)
    if out.exists() and not out.is_dir():
        raise InputError(f"output folder {str(out)!r} is a file")
    check_output(out / "sweep.json", "output folder")
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    with locked(out):
        remove_temporaries(runs_dir)
        recorded = {str(r["run_id"]): r for r in read_rows(out, set_aside=True)}
        states = [CaseProgress(c, recorded) for c in cases]
        reused = sum(s.reused for s in states)
        n_workers = workers or os.cpu_count() or 1
        backend = (
            dask_backend(scheduler, scheduler_timeout)
            if scheduler
            else local_backend(n_workers, out)
        )
        # sweep.json names this spec once its runs can start (a refused command leaves it)
        new, lost = _execute(spec, states, out, backend, runner, progress, cases)
        rows, results, md = _write_summary(out, spec, cases)
    log.info("sweep %s: %d new runs, %d reused, %d lost", spec.name, new, reused, lost)
    return SweepResult(
        out=out,
        rows=tuple(rows),
        cases=tuple(results),
        new_runs=new,
        reused_runs=reused,
        lost_runs=lost,
        wall_time_s=time.perf_counter() - wall0,
        summary_md=md,
    )


def _write_summary(
    out: Path, spec: SweepSpec, cases: tuple[Case, ...]
) -> tuple[list[dict[str, Any]], list[CaseResult], str]:
    """The recorded runs of the spec's cases, their tolerated pushes, ``summary.md``."""
    ids = {c.case_id for c in cases}
    rows = [r for r in read_rows(out) if r["case_id"] in ids]
    rows.sort(key=lambda r: (r["case_id"], r["magnitude"]))
    results = summarize(rows, spec.to_json())
    md = summary_markdown(results, rows, spec.description or spec.name)
    atomic.write_text(out / "summary.md", md + "\n")
    return rows, results, md


def _execute(
    spec: SweepSpec,
    states: list[CaseProgress],
    out: Path,
    backend: AbstractContextManager[Submit],
    runner: Callable[[RunConfig], Mapping[str, Any]],
    progress: bool,
    cases: tuple[Case, ...],
) -> tuple[int, int]:
    """Submit every case's runs as they become ready, store each result: (new, lost) runs.

    ``sweep.json`` is written once the backend is up.
    """
    import cloudpickle

    metadata = _part_metadata(spec)
    rrd_dir = out.resolve() / "rrd"
    sys_path = tuple(sys.path)
    bar = _progress_bar(spec, states, progress)
    new = lost = 0
    counts: dict[str, int] = {}
    in_flight: dict[Future[Any], tuple[CaseProgress, float]] = {}
    try:
        with backend as submit:
            write_sweep_json(out, spec, cases)
            if spec.rrd:
                rrd_dir.mkdir(exist_ok=True)

            def submit_ready(st: CaseProgress) -> None:
                for m in st.ready():
                    run_id = st.case.run_id(m)
                    rrd = rrd_dir / f"{run_id}.rrd" if spec.rrd else None
                    payload = cloudpickle.dumps((runner, st.case.config(m, rrd)))
                    in_flight[submit(Task(run_id, payload, sys_path, spec.time_limit))] = (st, m)
                    st.in_flight.add(m)

            for st in states:
                submit_ready(st)
            while in_flight:
                finished, _ = wait(list(in_flight), return_when=FIRST_COMPLETED)
                for fut in finished:
                    st, m = in_flight.pop(fut)
                    st.in_flight.discard(m)
                    before = st.remaining()
                    try:
                        result = fut.result()
                    except Exception as exc:
                        lost += 1
                        st.stopped = True
                        log.error("run %s could not be executed: %s", st.case.run_id(m), exc)
                        bar.total -= before
                        bar.refresh()
                        continue
                    rel = f"rrd/{st.case.run_id(m)}.rrd" if spec.rrd else None
                    row = run_row(st.case, m, result, rel)
                    write_part(out / "runs", row, metadata)
                    st.known[m] = bool(row["survived"])
                    new += 1
                    counts[row["outcome"]] = counts.get(row["outcome"], 0) + 1
                    log.debug("%s m=%g: %s", st.case.case_id, m, row["outcome"])
                    # a bisection that ends early needs fewer runs than estimated
                    bar.total -= before - 1 - st.remaining()
                    bar.update(1)
                    bar.set_postfix_str(", ".join(f"{k} {v}" for k, v in counts.items()))
                    submit_ready(st)
    finally:
        bar.close()
    return new, lost


def _part_metadata(spec: SweepSpec) -> dict[bytes, bytes]:
    """The metadata of every part file: the spec (as data and as TOML) and package versions."""
    return {
        b"fapa.sweep.spec": json.dumps(spec.to_json()).encode(),
        b"fapa.sweep.spec_toml": spec.source.encode(),
        b"fapa.sweep.versions": json.dumps(versions()).encode(),
    }


def _progress_bar(spec: SweepSpec, states: list[CaseProgress], progress: bool) -> Any:
    """A tqdm bar on stderr over the runs at most (disabled unless ``progress``)."""
    from tqdm import tqdm

    reused = sum(s.reused for s in states)
    return tqdm(
        total=reused + sum(s.remaining() for s in states),
        initial=reused,
        unit="run",
        desc=spec.name,
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
    )
