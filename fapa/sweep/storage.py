"""Sweep storage: one Parquet part file per finished run, written atomically, and the folder lock.

``DIR/runs/part-<run_id>.parquet`` holds one row (columns: :func:`schema`) with
the spec and package versions as file metadata; read them all with
``pyarrow.parquet.read_table(DIR / "runs")`` or :func:`read_rows`. A part file
that cannot be read with that schema (truncated, empty, another schema) is
reported and skipped; a sweep moves it to ``DIR/runs/corrupt/`` and runs it again.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import logging
import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from fapa import atomic
from fapa.errors import InputError
from fapa.sweep.cases import Case
from fapa.sweep.outcomes import survived
from fapa.sweep.spec import SweepSpec, is_number

log = logging.getLogger(__name__)

VOLATILE_COLUMNS = ("wall_time_s", "real_time_factor", "worker", "finished_at", "summary_json")
"""Result columns that differ between two executions of the same run (timing,
which process ran it, the full summary with its solve times)."""

PART_GLOB = "part-*.parquet"
"""The part files in ``DIR/runs``."""


def schema() -> Any:
    """The columns of a part file (a ``pyarrow.Schema``)."""
    import pyarrow as pa

    return pa.schema(
        [
            ("run_id", pa.string()),
            ("case_id", pa.string()),
            ("scene", pa.string()),
            ("plant", pa.string()),
            ("robot", pa.string()),
            ("adapt", pa.string()),
            ("replan", pa.bool_()),
            ("fapa_solver", pa.string()),
            ("mpc_solver", pa.string()),
            ("dir_x", pa.float64()),
            ("dir_y", pa.float64()),
            ("dir_z", pa.float64()),
            ("azimuth_deg", pa.float64()),
            ("t_nominal", pa.float64()),
            ("t_push", pa.float64()),
            ("phase", pa.float64()),
            ("phase_step", pa.int32()),
            ("seed", pa.int64()),
            ("push_duration", pa.float64()),
            ("stop_time", pa.float64()),
            ("magnitude", pa.float64()),
            ("outcome", pa.string()),
            ("survived", pa.bool_()),
            ("reason", pa.string()),
            ("t_end", pa.float64()),
            ("steps_taken", pa.int32()),
            ("steps_planned", pa.int32()),
            ("fapa_adaptations", pa.int32()),
            ("fapa_failures", pa.int32()),
            ("rrd", pa.string()),
            ("wall_time_s", pa.float64()),
            ("real_time_factor", pa.float64()),
            ("worker", pa.string()),
            ("finished_at", pa.string()),
            ("summary_json", pa.string()),
        ]
    )


def _schemas() -> tuple[Any, ...]:
    """The schemas a part file may have: :func:`schema`, and the one before ``replan``
    (its runs replanned: read as ``replan = True``)."""
    current = schema()
    return current, current.remove(current.get_field_index("replan"))


def _replan_default(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    for r in rows:
        if r.get("replan") is None:
            r["replan"] = True
    return rows


def versions() -> dict[str, str]:
    """Versions of Python and of the packages a run depends on."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": sys.version.split()[0]}
    for pkg in (
        "fapa",
        "numpy",
        "scipy",
        "proxsuite",
        "casadi",
        "mujoco",
        "pyarrow",
        "distributed",
    ):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def _int_or_none(v: Any) -> int | None:
    return int(v) if is_number(v) else None


def _float_or_none(v: Any) -> float | None:
    return float(v) if is_number(v) else None


def _case_columns(case: Case, magnitude: float) -> dict[str, Any]:
    return {
        "run_id": case.run_id(magnitude),
        "case_id": case.case_id,
        "scene": case.scene,
        "plant": case.plant,
        "robot": case.robot,
        "adapt": case.adapt,
        "replan": case.replan,
        "fapa_solver": case.fapa_solver,
        "mpc_solver": case.mpc_solver,
        "dir_x": case.direction[0],
        "dir_y": case.direction[1],
        "dir_z": case.direction[2],
        "azimuth_deg": case.azimuth_deg,
        "t_nominal": case.t_nominal,
        "t_push": case.t_push,
        "phase": case.phase,
        "phase_step": case.phase_step,
        "seed": case.seed,
        "push_duration": case.push_duration,
        "stop_time": case.stop_time,
        "magnitude": float(magnitude),
    }


def run_row(
    case: Case, magnitude: float, result: Mapping[str, Any], rrd: str | None
) -> dict[str, Any]:
    """The part-file row of a finished run.

    Args:
        case: the run's case.
        magnitude: its push magnitude [m/s²].
        result: what the worker returned (``outcome``, ``reason``, ``summary``,
            ``wall_time_s``, ``worker``).
        rrd: the recording's path relative to the output folder, if one was asked for.
    """
    s = result.get("summary") if isinstance(result.get("summary"), dict) else None
    fapa = s.get("fapa") if s is not None and isinstance(s.get("fapa"), dict) else None
    summary_json = None
    if s is not None:
        s = dict(s)
        if "rrd" in s:
            s["rrd"] = rrd  # relative to the output folder
        summary_json = json.dumps(s, default=str)
    rtf = s.get("real_time_factor") if s is not None else None
    t_end = s.get("t_end") if s is not None else None
    return {
        **_case_columns(case, magnitude),
        "outcome": result["outcome"],
        "survived": survived(result["outcome"]),
        "reason": result["reason"],
        "t_end": _float_or_none(t_end),
        "steps_taken": _int_or_none(s.get("steps_taken")) if s is not None else None,
        "steps_planned": _int_or_none(s.get("steps_planned")) if s is not None else None,
        "fapa_adaptations": _int_or_none(fapa.get("adaptations")) if fapa else None,
        "fapa_failures": _int_or_none(fapa.get("failures")) if fapa else None,
        "rrd": rrd if s is not None and rrd is not None and s.get("rrd") else None,
        "wall_time_s": float(result["wall_time_s"]),
        "real_time_factor": _float_or_none(rtf),
        "worker": str(result["worker"]),
        "finished_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "summary_json": summary_json,
    }


def write_part(runs_dir: Path, row: Mapping[str, Any], metadata: Mapping[bytes, bytes]) -> Path:
    """Write one row as ``runs_dir/part-<run_id>.parquet`` (complete or absent)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist([dict(row)], schema=schema().with_metadata(dict(metadata)))
    with atomic.AtomicPath(runs_dir / f"part-{row['run_id']}.parquet") as tmp:
        pq.write_table(table, tmp)
    return runs_dir / f"part-{row['run_id']}.parquet"


def remove_temporaries(runs_dir: Path) -> None:
    """Remove the part files' temporaries left by a killed sweep (hold the lock)."""
    for tmp in atomic.temporaries(runs_dir, PART_GLOB):
        tmp.unlink(missing_ok=True)


CORRUPT_DIR = "corrupt"
"""Where a sweep moves the part files it cannot read (in ``DIR/runs``)."""


def _read_part(path: Path) -> list[dict[str, Any]]:
    """The row of one part file; ValueError naming the problem when it is unreadable."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow raises ArrowInvalid, OSError, ...
        raise ValueError(f"{type(exc).__name__}: {exc}") from exc
    if not any(table.schema.remove_metadata().equals(x) for x in _schemas()):
        raise ValueError("its columns are not those of a part file")
    rows: list[dict[str, Any]] = _replan_default(table.to_pylist())
    if len(rows) != 1 or not rows[0]["run_id"] or path.name != f"part-{rows[0]['run_id']}.parquet":
        raise ValueError("it does not hold the one run its name says")
    return rows


def _read_all(paths: list[Path]) -> list[dict[str, Any]] | None:
    """Every part file at once, or None when one of them is not a good part file."""
    import pyarrow.dataset as ds

    schemas = _schemas()
    try:
        dataset = ds.dataset([str(p) for p in paths], schema=schemas[0], format="parquet")
        for fragment in dataset.get_fragments():  # the footers: every file has the columns
            if not any(fragment.physical_schema.remove_metadata().equals(x) for x in schemas):
                return None
        table = dataset.to_table()
    except Exception:
        return None
    rows: list[dict[str, Any]] = _replan_default(table.to_pylist())
    names = {f"part-{r['run_id']}.parquet" for r in rows if r["run_id"]}
    if len(rows) != len(paths) or names != {p.name for p in paths}:
        return None
    return rows


def read_rows(out: str | Path, set_aside: bool = False) -> list[dict[str, Any]]:
    """Every recorded run in an output folder, as dicts (columns: :func:`schema`).

    Args:
        out: the output folder.
        set_aside: move unreadable part files to ``runs/corrupt/`` (hold the
            lock); otherwise they are only skipped. Either way each is logged.
    """
    runs_dir = Path(out) / "runs"
    paths = sorted(runs_dir.glob(PART_GLOB))
    if not paths:
        return []
    fast = _read_all(paths)
    if fast is not None:
        return fast
    rows: list[dict[str, Any]] = []
    for path in paths:
        try:
            rows += _read_part(path)
        except ValueError as exc:
            if set_aside:
                dest = runs_dir / CORRUPT_DIR / path.name
                dest.parent.mkdir(exist_ok=True)
                path.replace(dest)
                log.warning("unreadable part file %s (%s): moved to %s, run again", path, exc, dest)
            else:
                log.warning("unreadable part file %s (%s): skipped", path, exc)
    return rows


def write_sweep_json(out: Path, spec: SweepSpec, cases: Sequence[Case]) -> None:
    """Write ``out/sweep.json``: the spec (as data and as TOML) and its case ids."""
    info = {
        "spec": spec.to_json(),
        "case_ids": [c.case_id for c in cases],
        "spec_toml": spec.source,
    }
    atomic.write_text(out / "sweep.json", json.dumps(info, indent=1) + "\n")


def sweep_info(out: str | Path) -> dict[str, Any] | None:
    """The last sweep written to a folder (``sweep.json``: ``spec``, ``case_ids``), or None."""
    path = Path(out) / "sweep.json"
    if not path.is_file():
        return None
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{str(path)!r} is unreadable: {exc}") from exc
    if not isinstance(info, dict) or not isinstance(info.get("spec"), dict):
        raise InputError(f"{str(path)!r} is not a sweep.json of fapa sweep")
    return info


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold the output folder's lock (``out/.lock``) for the block.

    Raises:
        InputError: another sweep holds it.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover (not POSIX): no lock
        yield
        return
    with open(out / ".lock", "w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            raise InputError(f"another sweep is writing to {str(out)!r}") from exc
        yield
