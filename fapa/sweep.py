"""Push-recovery sweeps: many runs over scenes × plants × adaptation modes × pushes.

A sweep is described by a TOML spec. Every combination of the lists is a
*case* (scene, plant, adaptation mode, push direction, push time, seed); each
case is run at a list of push magnitudes, or bisected on the magnitude::

    description = "one line"         # optional
    scenes = ["empty", "stairs"]     # shipped scene names or scene file paths
    plants = ["template"]            # optional, default ["template"]
    adapt = ["none", "f-fapa"]       # optional, default ["none"]
    robot = "template"               # optional: gait parameters (default: each plant's)
    fapa_solver = "default"          # optional
    mpc_solver = "structured"        # optional: IS-MPC backend
    directions = 16                  # N horizontal directions, k·360°/N from +x ...
    # directions = [[-2, -1, 0], [0, 1, 0]]   # ... or explicit [dx, dy, dz] (normalised)
    times = [4.5]                    # push start times [s] ...
    # phases = [0.0, 0.25, 0.5, 0.75]        # ... or gait phases of footstep `phase_step`:
    # phase_step = 4                         #     t = t_s^j + phase · (T_ds^j + T_ss^j)
    push_duration = 0.01             # [s], default 0.01
    magnitudes = [2.0, 6.0, 10.0]    # [m/s²] ...
    # bisection = { lo = 0.0, hi = 40.0, tol = 0.25 }   # ... or bisection on [lo, hi] [m/s²]
    seeds = [0]                      # optional, see below
    jitter = 0.0                     # [s] half-width of the seeded push-time offset
    time_limit = 600.0               # [s] wall time allowed for one run
    settle = 3.0                     # [s] stop this long after the push ends; false: whole plan
    rrd = false                      # write a rerun recording per run (DIR/rrd/<run_id>.rrd)

Unknown fields are refused; :func:`load_spec` and :func:`expand_cases` check
everything (scenes, plants, modes, magnitudes, push times against each scene's
plan) before anything runs, and raise :class:`fapa.errors.InputError` naming the
field.

Semantics:

* A run *survives* when its outcome is ``completed``. With ``settle`` (default
  3 s) a run stops ``settle`` seconds after the push ends (or at the end of the
  plan, whichever is first) and is ``completed`` if it got there.
* The simulations are deterministic. Seed 0 is the push time as given; seed
  k > 0 shifts every push time of the sweep by the same offset, drawn uniformly
  in [−jitter, jitter] by ``numpy.random.default_rng(k)``. Several seeds need
  ``jitter > 0``.
* Bisection assumes survival is monotone in the magnitude: it runs ``lo`` (if
  that fails the case tolerates nothing), then ``hi`` (if that survives the case
  tolerates at least ``hi``), then halves [lo, hi] until ``hi − lo ≤ tol``. A
  run that errs or times out counts as not surviving.
* The *tolerated* push of a case is the largest magnitude up to which every
  recorded run of the case survived (for a bisection: its final ``lo``); the
  table also gives the smallest magnitude that did not survive.

Execution (:func:`run_sweep`): runs go to a local pool of worker processes (one
per core by default) or to a Dask cluster. Every run executes in a separate
worker *server* process (one BLAS/OpenMP thread, started once and reused) so
that a run that hangs past ``time_limit`` is killed (outcome ``timeout``) and a
run that raises or kills its process is recorded (outcome ``error``) while the
sweep goes on. On Dask each worker keeps such server processes (a worker
plugin). Bisection steps of one case run one after the other; parallelism is
across cases and magnitudes.

Storage, in the output folder DIR:

* ``runs/part-<run_id>.parquet``: one row per finished run, written atomically
  as soon as it finishes, with the spec and package versions as file metadata.
  Read them all with ``pyarrow.parquet.read_table(DIR / "runs")`` or
  :func:`read_rows`. A run is identified by a stable hash of its case and
  magnitude, so a killed sweep loses at most the runs in flight, and rerunning
  the same command skips what is recorded (bisections resume from the recorded
  runs) — no duplicated or missing rows. The identity does not include the
  code: after changing the controller or a plant, use a new folder.
* ``sweep.json``: the spec and its case ids (what :mod:`fapa.sweep_plots` and
  the summary read); ``summary.md``: the tolerated push per case;
  ``workers.log``: the worker processes' log output (local pool).

The case runner is a parameter of :func:`run_sweep` (``runner=``): a
module-level function taking a :class:`fapa.run.RunConfig` and returning a
summary dict with at least ``outcome``. The default, :func:`default_runner`,
is :func:`fapa.run.run`; tests pass fakes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import hashlib
import json
import logging
import math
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
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from fapa.errors import FapaError, InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

if TYPE_CHECKING:
    from fapa.run import RunConfig

log = logging.getLogger(__name__)

SURVIVED = "completed"
"""The outcome of a run that survived its push."""

RUN_OUTCOMES = ("completed", "infeasible", "fell", "error", "timeout")
"""Outcomes of a sweep run: those of :func:`fapa.run.run` plus ``timeout``."""

VOLATILE_COLUMNS = ("wall_time_s", "real_time_factor", "worker", "finished_at", "summary_json")
"""Result columns that differ between two executions of the same run (timing,
which process ran it, the full summary with its solve times)."""

FORMAT_VERSION = 1
"""Version of the run identity and row format (part of every run id)."""

_FIELDS = {
    "description",
    "scenes",
    "plants",
    "adapt",
    "robot",
    "fapa_solver",
    "mpc_solver",
    "directions",
    "times",
    "phases",
    "phase_step",
    "push_duration",
    "magnitudes",
    "bisection",
    "seeds",
    "jitter",
    "time_limit",
    "settle",
    "rrd",
}
_BISECTION_FIELDS = {"lo", "hi", "tol"}
_START_TIMEOUT = 120.0  # [s] for a worker process to load a run (imports), not part of the limit
_PLUGIN_NAME = "fapa-sweep-servers"
_THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


# ---------------------------------------------------------------------------
# Spec


@dataclass(frozen=True)
class Bisection:
    """Bisection on the push magnitude.

    Attributes:
        lo: lower bound [m/s²] (≥ 0).
        hi: upper bound [m/s²] (> lo).
        tol: stop when hi − lo ≤ tol [m/s²] (> 0).
    """

    lo: float
    hi: float
    tol: float

    @property
    def max_runs(self) -> int:
        """Runs of a bisection at most: lo, hi and the halvings."""
        return 2 + _halvings(self.hi - self.lo, self.tol)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (see the module docstring for the format).

    Attributes:
        scenes: scene names or scene file paths.
        plants: ``"template"`` or full-body robot names.
        adapt: adaptation modes.
        directions: push directions, unit vectors (3,) in the world frame.
        magnitudes: push magnitudes [m/s²], or None with ``bisection``.
        bisection: bisection bounds, or None with ``magnitudes``.
        times: push start times [s], or None with ``phases``.
        phases: gait phases in [0, 1) of footstep ``phase_step``, or None.
        phase_step: footstep index j ≥ 1 the phases refer to.
        push_duration: push duration [s].
        seeds: seeds (0: the nominal push time).
        jitter: half-width of the seeded push-time offset [s].
        time_limit: wall time allowed per run [s].
        settle: stop a run this long after its push ends [s]; None: the whole plan.
        rrd: write a recording per run.
        robot: gait parameters; None: each plant's.
        fapa_solver: FAPA solver name.
        mpc_solver: IS-MPC backend.
        description: one line.
        source: the spec's TOML text.
        name: the spec file's name (without folders).
    """

    scenes: tuple[str, ...]
    directions: tuple[tuple[float, float, float], ...]
    plants: tuple[str, ...] = ("template",)
    adapt: tuple[str, ...] = ("none",)
    magnitudes: tuple[float, ...] | None = None
    bisection: Bisection | None = None
    times: tuple[float, ...] | None = None
    phases: tuple[float, ...] | None = None
    phase_step: int | None = None
    push_duration: float = 0.01
    seeds: tuple[int, ...] = (0,)
    jitter: float = 0.0
    time_limit: float = 600.0
    settle: float | None = 3.0
    rrd: bool = False
    robot: str | None = None
    fapa_solver: str = "default"
    mpc_solver: str = "structured"
    description: str = ""
    source: str = field(default="", compare=False, repr=False)
    name: str = field(default="spec", compare=False)

    def to_json(self) -> dict[str, Any]:
        """The spec as plain data (without its source text)."""
        d = dataclasses.asdict(self)
        d.pop("source")
        return d


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(
    value: object, where: str, *, minimum: float | None = None, strict: bool = False
) -> float:
    if not _is_number(value) or not math.isfinite(float(value)):  # type: ignore[arg-type]
        raise InputError(f"{where}: expected a finite number, got {value!r}")
    x = float(value)  # type: ignore[arg-type]
    if minimum is not None and (x <= minimum if strict else x < minimum):
        raise InputError(f"{where}: must be {'>' if strict else '>='} {minimum:g}, got {x:g}")
    return x


def _numbers(
    data: Mapping[str, Any], key: str, name: str, *, minimum: float | None = None
) -> tuple[float, ...]:
    raw = data[key]
    if not isinstance(raw, list) or not raw:
        raise InputError(f"{name}: {key}: expected a non-empty list of numbers, got {raw!r}")
    vals = tuple(_number(v, f"{name}: {key}[{i}]", minimum=minimum) for i, v in enumerate(raw))
    for i, v in enumerate(vals):
        if v in vals[:i]:
            raise InputError(f"{name}: {key}[{i}]: {v:g} is listed twice")
    return vals


def _strings(
    data: Mapping[str, Any], key: str, name: str, default: tuple[str, ...]
) -> tuple[str, ...]:
    if key not in data:
        return default
    raw = data[key]
    if not isinstance(raw, list) or not raw or not all(isinstance(s, str) and s for s in raw):
        raise InputError(f"{name}: {key}: expected a non-empty list of names, got {raw!r}")
    for i, s in enumerate(raw):
        if s in raw[:i]:
            raise InputError(f"{name}: {key}[{i}]: {s!r} is listed twice")
    return tuple(raw)


def _string(data: Mapping[str, Any], key: str, name: str, default: str | None) -> str | None:
    if key not in data:
        return default
    v = data[key]
    if not isinstance(v, str) or (key != "description" and not v):
        raise InputError(f"{name}: {key}: expected a string, got {v!r}")
    return v


def _directions(raw: object, name: str) -> tuple[tuple[float, float, float], ...]:
    if isinstance(raw, int) and not isinstance(raw, bool):
        if raw < 1:
            raise InputError(f"{name}: directions: need at least 1 direction, got {raw}")
        angles = [2.0 * math.pi * k / raw for k in range(raw)]
        return tuple((math.cos(a), math.sin(a), 0.0) for a in angles)
    if not isinstance(raw, list) or not raw:
        raise InputError(
            f"{name}: directions: expected a count (e.g. 16) or a list of [dx, dy, dz], got {raw!r}"
        )
    out: list[tuple[float, float, float]] = []
    for i, d in enumerate(raw):
        where = f"{name}: directions[{i}]"
        if not isinstance(d, list) or len(d) != 3:
            raise InputError(f"{where}: expected [dx, dy, dz], got {d!r}")
        v = np.array([_number(c, where) for c in d])
        n = float(np.linalg.norm(v))
        if n == 0.0:
            raise InputError(f"{where}: the direction must not be zero")
        u = v / n
        t = (float(u[0]), float(u[1]), float(u[2]))
        for j, prev in enumerate(out):
            if np.allclose(prev, t, atol=1e-12):
                raise InputError(f"{where}: repeats directions[{j}]")
        out.append(t)
    return tuple(out)


def parse_spec(data: Mapping[str, Any], name: str = "spec", source: str = "") -> SweepSpec:
    """Validate a spec's structure and values (scenes and plans: :func:`expand_cases`).

    Args:
        data: the parsed TOML.
        name: what to call the spec in messages (its file name).
        source: the TOML text, kept with the results.

    Raises:
        InputError: an unknown field, a missing field, or a bad value (named).
    """
    unknown = sorted(set(data) - _FIELDS)
    if unknown:
        raise InputError(
            f"{name}: unknown field(s) {', '.join(map(repr, unknown))}; "
            f"valid fields: {', '.join(sorted(_FIELDS))}"
        )
    for key in ("scenes", "directions"):
        if key not in data:
            raise InputError(f"{name}: {key}: missing (required)")
    scenes = _strings(data, "scenes", name, ())
    plants = _strings(data, "plants", name, ("template",))
    adapt = _strings(data, "adapt", name, ("none",))
    directions = _directions(data["directions"], name)

    if ("times" in data) == ("phases" in data):
        raise InputError(f"{name}: give exactly one of 'times' (push start times [s]) or 'phases'")
    times = phases = None
    phase_step = None
    if "times" in data:
        times = _numbers(data, "times", name, minimum=0.0)
        if "phase_step" in data:
            raise InputError(f"{name}: phase_step: only used with 'phases'")
    else:
        phases = _numbers(data, "phases", name, minimum=0.0)
        for i, p in enumerate(phases):
            if p >= 1.0:
                raise InputError(f"{name}: phases[{i}]: a phase is in [0, 1), got {p:g}")
        if "phase_step" not in data:
            raise InputError(
                f"{name}: phase_step: missing (the footstep index the phases refer to)"
            )
        ps = data["phase_step"]
        if not isinstance(ps, int) or isinstance(ps, bool) or ps < 1:
            raise InputError(f"{name}: phase_step: expected a footstep index >= 1, got {ps!r}")
        phase_step = ps

    if ("magnitudes" in data) == ("bisection" in data):
        raise InputError(
            f"{name}: give exactly one of 'magnitudes' (a list [m/s²]) or 'bisection' "
            "({ lo = ..., hi = ..., tol = ... })"
        )
    magnitudes = None
    bisection = None
    if "magnitudes" in data:
        magnitudes = _numbers(data, "magnitudes", name, minimum=0.0)
    else:
        b = data["bisection"]
        if not isinstance(b, dict):
            raise InputError(f"{name}: bisection: expected a table {{ lo, hi, tol }}, got {b!r}")
        bad = sorted(set(b) - _BISECTION_FIELDS)
        if bad:
            raise InputError(
                f"{name}: bisection: unknown field(s) {', '.join(map(repr, bad))}; "
                "valid fields: hi, lo, tol"
            )
        for k in ("lo", "hi", "tol"):
            if k not in b:
                raise InputError(f"{name}: bisection.{k}: missing")
        lo = _number(b["lo"], f"{name}: bisection.lo", minimum=0.0)
        hi = _number(b["hi"], f"{name}: bisection.hi", minimum=0.0)
        tol = _number(b["tol"], f"{name}: bisection.tol", minimum=0.0, strict=True)
        if hi <= lo:
            raise InputError(f"{name}: bisection.hi: must be > lo ({lo:g}), got {hi:g}")
        bisection = Bisection(lo, hi, tol)

    push_duration = _number(
        data.get("push_duration", 0.01), f"{name}: push_duration", minimum=0.0, strict=True
    )
    jitter = _number(data.get("jitter", 0.0), f"{name}: jitter", minimum=0.0)
    raw_seeds = data.get("seeds", [0])
    if not isinstance(raw_seeds, list) or not raw_seeds:
        raise InputError(f"{name}: seeds: expected a non-empty list of integers, got {raw_seeds!r}")
    for i, s in enumerate(raw_seeds):
        if not isinstance(s, int) or isinstance(s, bool) or s < 0:
            raise InputError(f"{name}: seeds[{i}]: expected an integer >= 0, got {s!r}")
        if s in raw_seeds[:i]:
            raise InputError(f"{name}: seeds[{i}]: {s} is listed twice")
    if len(raw_seeds) > 1 and jitter == 0.0:
        raise InputError(
            f"{name}: seeds: with jitter = 0 every seed is the same run; set jitter > 0 [s]"
        )
    time_limit = _number(
        data.get("time_limit", 600.0), f"{name}: time_limit", minimum=0.0, strict=True
    )
    raw_settle = data.get("settle", 3.0)
    settle: float | None
    if raw_settle is False:
        settle = None
    elif raw_settle is True:
        raise InputError(f"{name}: settle: give seconds after the push (e.g. 3.0) or false")
    else:
        settle = _number(raw_settle, f"{name}: settle", minimum=0.0)
    rrd = data.get("rrd", False)
    if not isinstance(rrd, bool):
        raise InputError(f"{name}: rrd: expected true or false, got {rrd!r}")
    return SweepSpec(
        scenes=scenes,
        plants=plants,
        adapt=adapt,
        directions=directions,
        magnitudes=magnitudes,
        bisection=bisection,
        times=times,
        phases=phases,
        phase_step=phase_step,
        push_duration=push_duration,
        seeds=tuple(raw_seeds),
        jitter=jitter,
        time_limit=time_limit,
        settle=settle,
        rrd=rrd,
        robot=_string(data, "robot", name, None),
        fapa_solver=_string(data, "fapa_solver", name, "default") or "default",
        mpc_solver=_string(data, "mpc_solver", name, "structured") or "structured",
        description=_string(data, "description", name, "") or "",
        source=source,
        name=name,
    )


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a spec file (see :func:`parse_spec`).

    Raises:
        InputError: missing or unreadable file, invalid TOML, or a bad field.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise InputError(f"cannot read the sweep spec {str(path)!r}: {exc.strerror}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p.name}: not valid TOML: {exc}") from exc
    return parse_spec(data, name=p.name, source=text)


# ---------------------------------------------------------------------------
# Cases


@dataclass(frozen=True)
class Case:
    """One case of a sweep: everything of a run except the push magnitude.

    Attributes:
        scene: scene name or path, as in the spec.
        plant: plant name.
        robot: gait parameters used (resolved).
        adapt: adaptation mode.
        fapa_solver: FAPA solver name.
        mpc_solver: IS-MPC backend.
        direction: push direction, unit vector (3,).
        t_nominal: push time before the seed's offset [s].
        t_push: push start time [s].
        phase: gait phase of the push, or None when times were given.
        phase_step: footstep the phase refers to, or None.
        seed: seed.
        push_duration: push duration [s].
        stop_time: sim time the run stops at [s]; None: the end of the plan.
        magnitudes: magnitudes to run [m/s²], or None.
        bisection: bisection bounds, or None.
    """

    scene: str
    plant: str
    robot: str
    adapt: str
    fapa_solver: str
    mpc_solver: str
    direction: tuple[float, float, float]
    t_nominal: float
    t_push: float
    phase: float | None
    phase_step: int | None
    seed: int
    push_duration: float
    stop_time: float | None
    magnitudes: tuple[float, ...] | None = None
    bisection: Bisection | None = None

    @property
    def azimuth_deg(self) -> float:
        """Direction of the push in the horizontal plane, from +x, in [0, 360) [deg]."""
        a = math.degrees(math.atan2(self.direction[1], self.direction[0])) % 360.0
        return round(a, 9) % 360.0

    def _key(self) -> dict[str, Any]:
        return {
            "format": FORMAT_VERSION,
            "scene": self.scene,
            "plant": self.plant,
            "robot": self.robot,
            "adapt": self.adapt,
            "fapa_solver": self.fapa_solver,
            "mpc_solver": self.mpc_solver,
            "direction": [round(c, 12) for c in self.direction],
            "t_nominal": round(self.t_nominal, 12),
            "t_push": round(self.t_push, 12),
            "phase": None if self.phase is None else round(self.phase, 12),
            "phase_step": self.phase_step,
            "seed": self.seed,
            "push_duration": round(self.push_duration, 12),
            "stop_time": None if self.stop_time is None else round(self.stop_time, 12),
        }

    @property
    def case_id(self) -> str:
        """Stable hash of the case (not of its magnitudes)."""
        return _hash(self._key())

    def run_id(self, magnitude: float) -> str:
        """Stable hash of the case and one magnitude [m/s²]: the identity of a run."""
        return _hash({**self._key(), "magnitude": round(float(magnitude), 12)})

    def config(self, magnitude: float, rrd: Path | None = None) -> RunConfig:
        """The run of this case at a magnitude [m/s²]."""
        from fapa.run import RunConfig
        from fapa.sim.push import make_push

        push = make_push(self.t_push, magnitude, self.direction, self.push_duration)
        return RunConfig(
            scene=self.scene,
            plant=self.plant,
            robot=self.robot,
            adapt=self.adapt,
            fapa_solver=self.fapa_solver,
            pushes=(push,),
            duration=self.stop_time,
            rrd=rrd,
            mpc_backend=self.mpc_solver,
        )


def _hash(key: Mapping[str, Any]) -> str:
    text = json.dumps(key, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def seed_offset(seed: int, jitter: float) -> float:
    """Push-time offset of a seed [s]: 0 for seed 0, else uniform in [−jitter, jitter]."""
    if seed == 0 or jitter == 0.0:
        return 0.0
    return float(np.random.default_rng(seed).uniform(-jitter, jitter))


def expand_cases(spec: SweepSpec) -> tuple[Case, ...]:
    """Every case of a spec, after checking it against the scenes and plants.

    Push times from phases use each scene's plan for the plant's robot:
    t = t_s^j + phase · (T_ds^j + T_ss^j) with j = ``phase_step``.

    Raises:
        InputError: unknown scene, plant, robot, mode or IS-MPC backend, a
            footstep index a plan does not have, or a push that does not end
            before the end of a scene's plan (the message names the field).
    """
    from fapa.mpc import BACKENDS
    from fapa.robot import load_robot
    from fapa.run import RunConfig, check_config, resolve_robot
    from fapa.scene import load_scene

    name = spec.name
    if spec.mpc_solver not in BACKENDS:
        raise InputError(
            f"{name}: mpc_solver: unknown IS-MPC backend {spec.mpc_solver!r}; "
            f"available: {', '.join(BACKENDS)}"
        )
    robots: dict[str, str] = {}
    for i, plant in enumerate(spec.plants):
        try:
            check_config(RunConfig(plant=plant))
        except InputError as exc:
            raise InputError(f"{name}: plants[{i}]: {exc}") from exc
        try:
            robots[plant] = resolve_robot(RunConfig(plant=plant, robot=spec.robot)).name
        except InputError as exc:
            field_name = "robot" if spec.robot is not None else f"plants[{i}]"
            raise InputError(f"{name}: {field_name}: {exc}") from exc
    for i, mode in enumerate(spec.adapt):
        try:
            check_config(RunConfig(adapt=mode))
        except InputError as exc:
            raise InputError(f"{name}: adapt[{i}]: {exc}") from exc
    scenes = {}
    for i, s in enumerate(spec.scenes):
        try:
            scenes[s] = load_scene(s)
        except InputError as exc:
            raise InputError(f"{name}: scenes[{i}]: {exc}") from exc

    cases: list[Case] = []
    for s in spec.scenes:
        for plant in spec.plants:
            robot = robots[plant]
            try:
                _, plan = scenes[s].build(load_robot(robot))
            except FapaError as exc:
                raise InputError(f"{name}: scene {s!r} for robot {robot!r}: {exc}") from exc
            # (nominal time, phase, field for messages)
            pushes: list[tuple[float, float | None, str]] = []
            if spec.times is not None:
                pushes = [(t, None, f"times[{i}]") for i, t in enumerate(spec.times)]
            else:
                assert spec.phases is not None and spec.phase_step is not None
                j = spec.phase_step
                if j >= len(plan.steps):
                    raise InputError(
                        f"{name}: phase_step: scene {s!r} has footsteps 1..{len(plan.steps) - 1}, "
                        f"got {j}"
                    )
                t0, dur = float(plan.start_times[j]), plan.steps[j].duration
                pushes = [(t0 + p * dur, p, f"phases[{i}]") for i, p in enumerate(spec.phases)]
            for t_nom, phase, where in pushes:
                for k, seed in enumerate(spec.seeds):
                    t = t_nom + seed_offset(seed, spec.jitter)
                    by = f" (seeds[{k}] = {seed} moves it to {t:g} s)" if t != t_nom else ""
                    if t < 0.0:
                        raise InputError(f"{name}: {where}: the push starts before 0 s{by}")
                    end = t + spec.push_duration
                    if end >= plan.duration:
                        raise InputError(
                            f"{name}: {where}: a push at {t:g} s does not end before the end of "
                            f"scene {s!r}'s plan ({plan.duration:g} s){by}"
                        )
                    stop = None
                    if spec.settle is not None and end + spec.settle < plan.duration:
                        stop = end + spec.settle
                    for mode in spec.adapt:
                        for d in spec.directions:
                            cases.append(
                                Case(
                                    scene=s,
                                    plant=plant,
                                    robot=robot,
                                    adapt=mode,
                                    fapa_solver=spec.fapa_solver,
                                    mpc_solver=spec.mpc_solver,
                                    direction=d,
                                    t_nominal=t_nom,
                                    t_push=t,
                                    phase=phase,
                                    phase_step=spec.phase_step if phase is not None else None,
                                    seed=seed,
                                    push_duration=spec.push_duration,
                                    stop_time=stop,
                                    magnitudes=spec.magnitudes,
                                    bisection=spec.bisection,
                                )
                            )
    return tuple(cases)


# ---------------------------------------------------------------------------
# Bisection


def _halvings(width: float, tol: float) -> int:
    n = 0
    while width > tol:
        width *= 0.5
        n += 1
    return n


@dataclass(frozen=True)
class BisectionState:
    """Where a bisection stands given the runs so far.

    Attributes:
        next: the magnitude to run next [m/s²], or None when finished.
        lo: largest magnitude known to survive [m/s²], or None (lo not run or failed).
        hi: smallest magnitude known to fail [m/s²], or None.
        remaining: runs left at most.
    """

    next: float | None
    lo: float | None
    hi: float | None
    remaining: int


def bisection_state(b: Bisection, known: Mapping[float, bool]) -> BisectionState:
    """Replay a bisection over the known outcomes (magnitude → survived).

    The sequence of magnitudes is a function of the outcomes only, so a
    bisection resumes exactly from its recorded runs.
    """
    if b.lo not in known:
        return BisectionState(b.lo, None, None, b.max_runs)
    if not known[b.lo]:
        return BisectionState(None, None, b.lo, 0)
    if b.hi not in known:
        return BisectionState(b.hi, b.lo, None, b.max_runs - 1)
    if known[b.hi]:
        return BisectionState(None, b.hi, None, 0)
    lo, hi = b.lo, b.hi
    while hi - lo > b.tol:
        mid = 0.5 * (lo + hi)
        if mid not in known:
            return BisectionState(mid, lo, hi, _halvings(hi - lo, b.tol))
        if known[mid]:
            lo = mid
        else:
            hi = mid
    return BisectionState(None, lo, hi, 0)


class _CaseProgress:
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


# ---------------------------------------------------------------------------
# Worker processes


def default_runner(config: RunConfig) -> dict[str, Any]:
    """The case runner of the CLI: :func:`fapa.run.run`; returns the run summary."""
    from fapa.run import run

    return run(config).summary


@dataclass(frozen=True)
class _Task:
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


def _serve() -> None:
    """Entry point of a worker server process (started by :class:`_RunServer`).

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


class _RunServer:
    """A worker server process: runs one run at a time, killed when it overruns."""

    def __init__(self, stderr: IO[Any] | None) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "from fapa.sweep import _serve; _serve()"],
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

    def call(self, task: _Task) -> dict[str, Any]:
        """Run a task; a result dict whatever happens to the run."""
        t0 = time.monotonic()
        try:
            _write_frame(self._in, (task.sys_path, task.payload))
            ack = _read_frame(self._out, time.monotonic() + _START_TIMEOUT)
            if ack is None:
                self.kill()
                return _result(
                    "error",
                    f"the worker process did not load the run within {_START_TIMEOUT:g} s",
                    time.monotonic() - t0,
                    self.name,
                )
            t0 = time.monotonic()
            msg = _read_frame(self._out, t0 + task.time_limit)
        except (EOFError, OSError, pickle.UnpicklingError):
            wall = time.monotonic() - t0
            try:
                code: int | None = self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                code = None
            self.kill()
            return _result(
                "error",
                f"the worker process died during the run ({_exit_text(code)})",
                wall,
                self.name,
            )
        if msg is None:
            self.kill()
            return _result(
                "timeout",
                f"no result within the time limit of {task.time_limit:g} s; the run was killed",
                time.monotonic() - t0,
                self.name,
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


class _ServerPool:
    """Worker servers shared by the threads of one process; one run per server at a time."""

    def __init__(self, stderr: IO[Any] | None = None) -> None:
        self._stderr = stderr
        self._idle: list[_RunServer] = []
        self._busy: set[_RunServer] = set()
        self._lock = threading.Lock()
        self._closed = False

    def execute(self, task: _Task) -> dict[str, Any]:
        with self._lock:
            if self._closed:
                raise RuntimeError("the worker pool is closed")
            server = self._idle.pop() if self._idle else _RunServer(self._stderr)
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


def _dask_plugin() -> Any:
    """A Dask worker plugin holding each worker's server processes.

    The class is made here so that importing :mod:`fapa.sweep` (every worker
    server does) does not import distributed.
    """
    from distributed.diagnostics.plugin import WorkerPlugin

    class SweepServers(WorkerPlugin):  # type: ignore[misc]
        idempotent = False

        def setup(self, worker: Any) -> None:
            self.pool = _ServerPool()

        def teardown(self, worker: Any) -> None:
            self.pool.close()

    return SweepServers()


def _dask_execute(task: _Task) -> dict[str, Any]:
    """The Dask task: run on one of this worker's server processes."""
    from distributed import get_worker

    plugin: Any = get_worker().plugins[_PLUGIN_NAME]
    return plugin.pool.execute(task)  # type: ignore[no-any-return]


@contextlib.contextmanager
def _local_backend(workers: int, out: Path) -> Iterator[Callable[[_Task], Future[Any]]]:
    logf = open(out / "workers.log", "ab")  # closed below
    pool = _ServerPool(logf)
    executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="fapa-sweep")
    try:
        yield lambda task: executor.submit(pool.execute, task)
    finally:
        executor.shutdown(wait=False, cancel_futures=True)
        pool.close()
        executor.shutdown(wait=True)
        logf.close()


@contextlib.contextmanager
def _dask_backend(address: str) -> Iterator[Callable[[_Task], Future[Any]]]:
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


# ---------------------------------------------------------------------------
# Storage


def _schema() -> Any:
    import pyarrow as pa

    return pa.schema(
        [
            ("run_id", pa.string()),
            ("case_id", pa.string()),
            ("scene", pa.string()),
            ("plant", pa.string()),
            ("robot", pa.string()),
            ("adapt", pa.string()),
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


def _versions() -> dict[str, str]:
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
    return int(v) if _is_number(v) else None


def _float_or_none(v: Any) -> float | None:
    return float(v) if _is_number(v) else None


def _row(
    case: Case, magnitude: float, result: Mapping[str, Any], rrd: str | None
) -> dict[str, Any]:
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
        "run_id": case.run_id(magnitude),
        "case_id": case.case_id,
        "scene": case.scene,
        "plant": case.plant,
        "robot": case.robot,
        "adapt": case.adapt,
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
        "outcome": result["outcome"],
        "survived": result["outcome"] == SURVIVED,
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


def _write_part(runs_dir: Path, row: Mapping[str, Any], metadata: Mapping[bytes, bytes]) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = _schema().with_metadata(dict(metadata))
    table = pa.Table.from_pylist([dict(row)], schema=schema)
    path = runs_dir / f"part-{row['run_id']}.parquet"
    tmp = runs_dir / f".{path.name}.{os.getpid()}.tmp"
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def read_rows(out: str | Path) -> list[dict[str, Any]]:
    """Every recorded run in an output folder, as dicts (columns: see the part files)."""
    import pyarrow.dataset as ds

    runs_dir = Path(out) / "runs"
    files = sorted(str(p) for p in runs_dir.glob("part-*.parquet"))
    if not files:
        return []
    table = ds.dataset(files, schema=_schema(), format="parquet").to_table()
    rows: list[dict[str, Any]] = table.to_pylist()
    return rows


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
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


# ---------------------------------------------------------------------------
# Summary


@dataclass(frozen=True)
class CaseResult:
    """What a case tolerated.

    Attributes:
        case_id: the case.
        scene: scene.
        plant: plant.
        adapt: adaptation mode.
        direction: push direction (3,).
        azimuth_deg: its azimuth [deg].
        t_push: push time [s].
        phase: gait phase, or None.
        phase_step: footstep of the phase, or None.
        seed: seed.
        tolerated: largest magnitude up to which every run survived [m/s²];
            None when the smallest run did not survive.
        failed_at: smallest magnitude that did not survive [m/s²]; None: all survived.
        failed_outcome: the outcome of that run.
        runs: recorded runs.
        monotone: False when some magnitude above ``failed_at`` survived.
    """

    case_id: str
    scene: str
    plant: str
    adapt: str
    direction: tuple[float, float, float]
    azimuth_deg: float
    t_push: float
    phase: float | None
    phase_step: int | None
    seed: int
    tolerated: float | None
    failed_at: float | None
    failed_outcome: str | None
    runs: int
    monotone: bool


def summarize(
    rows: Sequence[Mapping[str, Any]], order: Mapping[str, Sequence[str]] | None = None
) -> list[CaseResult]:
    """The tolerated push of every case in ``rows``.

    Args:
        rows: recorded runs (see :func:`read_rows`).
        order: list the scenes, plants and modes in this order (``scenes``,
            ``plants``, ``adapt`` lists, e.g. :meth:`SweepSpec.to_json`);
            default: alphabetical. Then by push time, seed and azimuth.
    """
    by_case: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        by_case.setdefault(str(r["case_id"]), []).append(r)
    out = []
    for cid, rs in by_case.items():
        rs = sorted(rs, key=lambda r: float(r["magnitude"]))
        tolerated = None
        failed = None
        for r in rs:
            if not r["survived"]:
                failed = r
                break
            tolerated = float(r["magnitude"])
        monotone = failed is None or all(
            not r["survived"] for r in rs if float(r["magnitude"]) > float(failed["magnitude"])
        )
        r0 = rs[0]
        out.append(
            CaseResult(
                case_id=cid,
                scene=str(r0["scene"]),
                plant=str(r0["plant"]),
                adapt=str(r0["adapt"]),
                direction=(float(r0["dir_x"]), float(r0["dir_y"]), float(r0["dir_z"])),
                azimuth_deg=float(r0["azimuth_deg"]),
                t_push=float(r0["t_push"]),
                phase=None if r0["phase"] is None else float(r0["phase"]),
                phase_step=None if r0["phase_step"] is None else int(r0["phase_step"]),
                seed=int(r0["seed"]),
                tolerated=tolerated,
                failed_at=None if failed is None else float(failed["magnitude"]),
                failed_outcome=None if failed is None else str(failed["outcome"]),
                runs=len(rs),
                monotone=monotone,
            )
        )
    order = order or {}

    def rank(key: str, value: str) -> tuple[int, str]:
        names = list(order.get(key, ()))
        return (names.index(value), "") if value in names else (len(names), value)

    out.sort(
        key=lambda c: (
            rank("scenes", c.scene),
            rank("plants", c.plant),
            c.t_push,
            c.seed,
            rank("adapt", c.adapt),
            c.azimuth_deg,
        )
    )
    return out


def push_label(c: CaseResult) -> str:
    """When the push of a case starts, for tables and plot titles."""
    if c.phase is not None:
        label = f"step {c.phase_step}, phase {c.phase:g} (t = {c.t_push:.3g} s)"
    else:
        label = f"t = {c.t_push:g} s"
    if c.seed:
        label += f", seed {c.seed}"
    return label


def cell(c: CaseResult) -> str:
    """A case's tolerated push as a table cell (see :func:`summary_markdown`)."""
    if c.tolerated is None:
        text = f"< {c.failed_at:.2f}" if c.failed_at is not None else "—"
    elif c.failed_at is None:
        text = f"≥ {c.tolerated:.2f}"
    else:
        text = f"{c.tolerated:.2f}"
    if c.failed_outcome in ("error", "timeout"):
        text += " †"
    if not c.monotone:
        text += " *"
    return text


def _fmt_dir(d: tuple[float, float, float]) -> str:
    return "(" + ", ".join(f"{v:+.3f}" for v in d) + ")"


def summary_markdown(
    results: Sequence[CaseResult], rows: Sequence[Mapping[str, Any]], title: str = ""
) -> str:
    """The summary table: tolerated push per direction (rows) and mode (columns)."""
    lines = [f"# Push-recovery sweep{': ' + title if title else ''}", ""]
    counts = {o: 0 for o in RUN_OUTCOMES}
    for r in rows:
        counts[str(r["outcome"])] = counts.get(str(r["outcome"]), 0) + 1
    lines += [
        f"{len(rows)} runs, {len(results)} cases; outcomes: "
        + ", ".join(f"{k} {v}" for k, v in counts.items()),
        "",
        "Tolerated push [m/s²]: the largest magnitude up to which every run of the case "
        "survived (outcome `completed`); `≥ x`: the largest magnitude tried survived; "
        "`< x`: the smallest did not; † the first failure was an error or timeout; "
        "* a larger magnitude survived again.",
        "",
    ]
    groups: dict[tuple[str, str, str], list[CaseResult]] = {}
    for c in results:
        groups.setdefault((c.scene, c.plant, push_label(c)), []).append(c)
    for (scene, plant, label), cs in groups.items():
        modes = list(dict.fromkeys(c.adapt for c in cs))
        lines += [f"## {scene}, {plant}, push at {label}", ""]
        lines.append("| azimuth [°] | direction | " + " | ".join(modes) + " |")
        lines.append("| ---: | :---: | " + " | ".join("---:" for _ in modes) + " |")
        by_dir: dict[tuple[float, float, float], dict[str, CaseResult]] = {}
        for c in cs:
            by_dir.setdefault(c.direction, {})[c.adapt] = c
        for d, per in sorted(by_dir.items(), key=lambda kv: next(iter(kv[1].values())).azimuth_deg):
            az = next(iter(per.values())).azimuth_deg
            cells = [cell(per[m]) if m in per else "" for m in modes]
            lines.append(f"| {az:.1f} | {_fmt_dir(d)} | " + " | ".join(cells) + " |")
        means = []
        for m in modes:
            vals = [c.tolerated or 0.0 for c in cs if c.adapt == m]
            means.append(f"{np.mean(vals):.2f} / {np.min(vals):.2f}" if vals else "")
        lines.append("| mean / min | | " + " | ".join(means) + " |")
        lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------------------
# The sweep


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


def sweep_info(out: str | Path) -> dict[str, Any] | None:
    """The last sweep written to a folder (``sweep.json``: ``spec``, ``case_ids``), or None."""
    path = Path(out) / "sweep.json"
    if not path.is_file():
        return None
    info: dict[str, Any] = json.loads(path.read_text())
    return info


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    runner: Callable[[RunConfig], Mapping[str, Any]] = default_runner,
    progress: bool = False,
) -> SweepResult:
    """Run every case of a spec, resuming from what ``out`` already holds.

    Args:
        spec: the sweep.
        out: output folder (created).
        workers: local worker processes (default: the number of cores).
        scheduler: address of a Dask scheduler; runs go to its cluster instead.
        runner: the case runner, a module-level function ``RunConfig → summary``
            (pickled by reference into the worker processes).
        progress: show a progress bar on stderr.

    Raises:
        InputError: a bad spec (before anything is written), a bad worker
            count, an output path that is a file, another sweep writing to
            ``out``, or an unreachable Dask scheduler.
    """
    import cloudpickle

    wall0 = time.perf_counter()
    cases = expand_cases(spec)
    out = Path(out)
    if workers is not None and workers < 1:
        raise InputError(f"--workers: need at least 1 worker process, got {workers}")
    if out.exists() and not out.is_dir():
        raise InputError(f"output folder {str(out)!r} is a file")
    n_workers = workers or os.cpu_count() or 1
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    with _locked(out):
        for tmp in runs_dir.glob(".part-*.tmp"):  # left by a killed sweep
            tmp.unlink(missing_ok=True)
        case_ids = [c.case_id for c in cases]
        spec_json = spec.to_json()
        _atomic_write(
            out / "sweep.json",
            json.dumps(
                {"spec": spec_json, "case_ids": case_ids, "spec_toml": spec.source}, indent=1
            )
            + "\n",
        )
        metadata = {
            b"fapa.sweep.spec": json.dumps(spec_json).encode(),
            b"fapa.sweep.spec_toml": spec.source.encode(),
            b"fapa.sweep.versions": json.dumps(_versions()).encode(),
        }
        recorded = {str(r["run_id"]): r for r in read_rows(out)}
        states = [_CaseProgress(c, recorded) for c in cases]
        reused = sum(s.reused for s in states)
        rrd_dir = out.resolve() / "rrd"
        if spec.rrd:
            rrd_dir.mkdir(exist_ok=True)
        sys_path = tuple(sys.path)
        new = lost = 0
        counts: dict[str, int] = {}

        from tqdm import tqdm

        bar = tqdm(
            total=reused + sum(s.remaining() for s in states),
            initial=reused,
            unit="run",
            desc=spec.name,
            file=sys.stderr,
            disable=not progress,
            dynamic_ncols=True,
        )
        backend = _dask_backend(scheduler) if scheduler else _local_backend(n_workers, out)
        try:
            with backend as submit:
                in_flight: dict[Future[Any], tuple[_CaseProgress, float]] = {}

                def submit_ready(st: _CaseProgress) -> None:
                    for m in st.ready():
                        run_id = st.case.run_id(m)
                        rrd = rrd_dir / f"{run_id}.rrd" if spec.rrd else None
                        payload = cloudpickle.dumps((runner, st.case.config(m, rrd)))
                        task = _Task(run_id, payload, sys_path, spec.time_limit)
                        in_flight[submit(task)] = (st, m)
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
                        row = _row(st.case, m, result, rel)
                        _write_part(runs_dir, row, metadata)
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

        ids = set(case_ids)
        rows = [r for r in read_rows(out) if r["case_id"] in ids]
        rows.sort(key=lambda r: (r["case_id"], r["magnitude"]))
        results = summarize(rows, spec_json)
        title = spec.description or spec.name
        md = summary_markdown(results, rows, title)
        _atomic_write(out / "summary.md", md + "\n")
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
