"""The sweep spec: a TOML file, validated field by field (format: experiments/sweeps/README.md).

Unknown fields are refused; every error is an :class:`fapa.errors.InputError`
naming the spec and the field. Ranges: at most :data:`MAX_DIRECTIONS`
directions and :data:`MAX_LIST` entries per list, times in [0, 3600] s,
magnitudes in [0, 1e6] m/s², ``push_duration`` in (0, 10] s, ``jitter`` in
[0, 60] s, ``time_limit`` in (0, 86400] s, ``settle`` in [0, 3600] s, seeds in
[0, 2³² − 1], a bisection of at most :data:`MAX_HALVINGS` halvings, and at most
``max_runs`` runs in all (default :data:`MAX_RUNS`, up to :data:`RUNS_LIMIT`).
What needs the scenes and plants (push times against each plan) is checked by
:func:`fapa.sweep.cases.expand_cases`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fapa import checks
from fapa.errors import InputError
from fapa.sim.push import MAX_DURATION, MAX_MAGNITUDE, MAX_TIME
from fapa.sweep.bisection import Bisection

MAX_DIRECTIONS = 360
"""Most push directions of a spec."""
MAX_LIST = 1000
"""Most entries of any other list of a spec."""
MAX_HALVINGS = 30
"""Most halvings of a bisection: tol ≥ (hi − lo) / 2³⁰."""
MAX_RUNS = 10_000
"""Most runs of a spec unless its ``max_runs`` field allows more."""
RUNS_LIMIT = 1_000_000
"""Largest ``max_runs`` a spec may ask for."""
RUN_COST = (15.0, 20e3)
"""Rough cost of one template run for the messages: (CPU seconds, bytes of part file)."""

_FIELDS = frozenset(
    {
        "description",
        "scenes",
        "worlds",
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
        "max_runs",
        "replan",
    }
)
"""The fields of a spec."""
_BISECTION_FIELDS = frozenset({"lo", "hi", "tol"})
"""The fields of a spec's ``bisection`` table."""


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (format: experiments/sweeps/README.md).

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
        replan: on-line replanning on (True) and/or off (False) on scenes planned
            to a goal; every value is a case.
        robot: gait parameters; None: each plant's.
        fapa_solver: FAPA solver name.
        mpc_solver: IS-MPC QP solver.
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
    replan: tuple[bool, ...] = (True,)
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


is_number = checks.is_number


def _number(
    value: object,
    where: str,
    *,
    minimum: float | None = None,
    strict: bool = False,
    maximum: float | None = None,
) -> float:
    return checks.number(value, where, minimum, maximum, lo_open=strict)


def _list(raw: object, where: str, what: str, limit: int = MAX_LIST) -> list[Any]:
    if not isinstance(raw, list) or not 1 <= len(raw) <= limit:
        raise InputError(f"{where}: expected a list of 1 to {limit} {what}, got {_short(raw)}")
    return raw


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:57]}..."


def _numbers(
    data: Mapping[str, Any],
    key: str,
    name: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
) -> tuple[float, ...]:
    raw = _list(data[key], f"{name}: {key}", "numbers")
    vals = tuple(
        _number(v, f"{name}: {key}[{i}]", minimum=minimum, maximum=maximum)
        for i, v in enumerate(raw)
    )
    for i, v in enumerate(vals):
        if v in vals[:i]:
            raise InputError(f"{name}: {key}[{i}]: {v:g} is listed twice")
    return vals


def _strings(
    data: Mapping[str, Any], key: str, name: str, default: tuple[str, ...]
) -> tuple[str, ...]:
    if key not in data:
        return default
    raw = _list(data[key], f"{name}: {key}", "names")
    if not all(isinstance(s, str) and s.strip() for s in raw):
        raise InputError(f"{name}: {key}: expected a list of non-empty names, got {_short(raw)}")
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
        checks.integer(raw, f"{name}: directions", 1, MAX_DIRECTIONS)
        angles = [2.0 * math.pi * k / raw for k in range(raw)]
        return tuple((math.cos(a), math.sin(a), 0.0) for a in angles)
    if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_DIRECTIONS:
        raise InputError(
            f"{name}: directions: expected a count (e.g. 16) or a list of 1 to "
            f"{MAX_DIRECTIONS} [dx, dy, dz], got {_short(raw)}"
        )
    out: list[tuple[float, float, float]] = []
    for i, d in enumerate(raw):
        where = f"{name}: directions[{i}]"
        if not isinstance(d, list) or len(d) != 3:
            raise InputError(f"{where}: expected [dx, dy, dz], got {d!r}")
        v = np.array([_number(c, where) for c in d])
        scale = float(np.max(np.abs(v)))
        if scale == 0.0:
            raise InputError(f"{where}: the direction must not be zero")
        u = (v / scale) / float(np.linalg.norm(v / scale))  # scaled first: no overflow
        t = (float(u[0]), float(u[1]), float(u[2]))
        for j, prev in enumerate(out):
            if np.allclose(prev, t, atol=1e-12):
                raise InputError(f"{where}: repeats directions[{j}]")
        out.append(t)
    return tuple(out)


def _check_fields(data: Mapping[str, Any], name: str) -> None:
    unknown = sorted(set(data) - _FIELDS)
    if unknown:
        raise InputError(
            f"{name}: unknown field(s) {', '.join(map(repr, unknown))}; "
            f"valid fields: {', '.join(sorted(_FIELDS))}"
        )
    if "scenes" not in data and "worlds" not in data:
        raise InputError(f"{name}: scenes or worlds: missing (one is required)")
    if "directions" not in data:
        raise InputError(f"{name}: directions: missing (required)")


MAX_WORLD_SEEDS = 1000
"""Most seeds of one world kind in a spec."""


def _worlds(raw: object, name: str) -> tuple[str, ...]:
    """Scene names ``world:KIND:SEED`` of ``worlds = [{ kind, seeds | count }, ...]``."""
    tables = [raw] if isinstance(raw, dict) else _list(raw, f"{name}: worlds", "world tables")
    out: list[str] = []
    for i, t in enumerate(tables):
        where = f"{name}: worlds[{i}]"
        if not isinstance(t, dict) or set(t) - {"kind", "seeds", "count"} or "kind" not in t:
            raise InputError(f"{where}: expected {{ kind = NAME, seeds = [...] or count = N }}")
        from fapa.worlds import KINDS

        if t["kind"] not in KINDS:
            raise InputError(f"{where}.kind: unknown {t['kind']!r}; kinds: {', '.join(KINDS)}")
        if ("seeds" in t) == ("count" in t):
            raise InputError(f"{where}: give seeds = [...] or count = N, not both")
        seeds = t["seeds"] if "seeds" in t else list(range(_count(t["count"], where)))
        if not isinstance(seeds, list) or not 1 <= len(seeds) <= MAX_WORLD_SEEDS:
            raise InputError(f"{where}.seeds: expected 1 to {MAX_WORLD_SEEDS} seeds")
        for seed in seeds:
            if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
                raise InputError(f"{where}.seeds: expected integers in [0, 2^32), got {seed!r}")
            out.append(f"world:{t['kind']}:{seed}")
    return tuple(out)


def _count(raw: object, where: str) -> int:
    if isinstance(raw, bool) or not isinstance(raw, int) or not 1 <= raw <= MAX_WORLD_SEEDS:
        raise InputError(f"{where}.count: expected an integer in [1, {MAX_WORLD_SEEDS}]")
    return raw


def _push_times(
    data: Mapping[str, Any], name: str
) -> tuple[tuple[float, ...] | None, tuple[float, ...] | None, int | None]:
    """``times``, or ``phases`` with their ``phase_step``: (times, phases, phase_step)."""
    if ("times" in data) == ("phases" in data):
        raise InputError(f"{name}: give exactly one of 'times' (push start times [s]) or 'phases'")
    if "times" in data:
        times = _numbers(data, "times", name, minimum=0.0, maximum=MAX_TIME)
        if "phase_step" in data:
            raise InputError(f"{name}: phase_step: only used with 'phases'")
        return times, None, None
    phases = _numbers(data, "phases", name, minimum=0.0)
    for i, p in enumerate(phases):
        if p >= 1.0:
            raise InputError(f"{name}: phases[{i}]: a phase is in [0, 1), got {p:g}")
    if "phase_step" not in data:
        raise InputError(f"{name}: phase_step: missing (the footstep index the phases refer to)")
    ps = checks.integer(data["phase_step"], f"{name}: phase_step", 1, 100_000)
    return None, phases, ps


def _magnitudes(
    data: Mapping[str, Any], name: str
) -> tuple[tuple[float, ...] | None, Bisection | None]:
    """``magnitudes`` or ``bisection``: (magnitudes, bisection)."""
    if ("magnitudes" in data) == ("bisection" in data):
        raise InputError(
            f"{name}: give exactly one of 'magnitudes' (a list [m/s²]) or 'bisection' "
            "({ lo = ..., hi = ..., tol = ... })"
        )
    if "magnitudes" in data:
        return _numbers(data, "magnitudes", name, minimum=0.0, maximum=MAX_MAGNITUDE), None
    return None, _bisection(data["bisection"], name)


def _bisection(b: object, name: str) -> Bisection:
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
    lo = _number(b["lo"], f"{name}: bisection.lo", minimum=0.0, maximum=MAX_MAGNITUDE)
    hi = _number(b["hi"], f"{name}: bisection.hi", minimum=0.0, maximum=MAX_MAGNITUDE)
    if hi <= lo:
        raise InputError(f"{name}: bisection.hi: must be > lo ({lo:g}), got {hi:g}")
    smallest = (hi - lo) / 2.0**MAX_HALVINGS
    tol = _number(b["tol"], f"{name}: bisection.tol", minimum=0.0, strict=True)
    if tol < smallest:
        raise InputError(
            f"{name}: bisection.tol: must be >= (hi - lo) / 2^{MAX_HALVINGS} = {smallest:.3g} "
            f"(at most {MAX_HALVINGS} halvings), got {tol:g}"
        )
    return Bisection(lo, hi, tol)


def _seeds(data: Mapping[str, Any], name: str, jitter: float) -> tuple[int, ...]:
    raw = _list(data.get("seeds", [0]), f"{name}: seeds", "integers")
    for i, s in enumerate(raw):
        checks.integer(s, f"{name}: seeds[{i}]", 0, 2**32 - 1)
        if s in raw[:i]:
            raise InputError(f"{name}: seeds[{i}]: {s} is listed twice")
    if len(raw) > 1 and jitter == 0.0:
        raise InputError(
            f"{name}: seeds: with jitter = 0 every seed is the same run; set jitter > 0 [s]"
        )
    return tuple(raw)


def _settle(data: Mapping[str, Any], name: str) -> float | None:
    raw = data.get("settle", 3.0)
    if raw is False:
        return None
    if raw is True:
        raise InputError(f"{name}: settle: give seconds after the push (e.g. 3.0) or false")
    return _number(raw, f"{name}: settle", minimum=0.0, maximum=MAX_TIME)


def _check_runs(data: Mapping[str, Any], name: str, cases: int, per_case: int) -> None:
    """Refuse more runs than ``max_runs`` (default :data:`MAX_RUNS`), saying what they cost."""
    limit = MAX_RUNS
    if "max_runs" in data:
        limit = checks.integer(data["max_runs"], f"{name}: max_runs", 1, RUNS_LIMIT)
    runs = cases * per_case
    if runs > limit:
        cpu_h, size = runs * RUN_COST[0] / 3600.0, runs * RUN_COST[1] / 1e9
        raise InputError(
            f"{name}: the spec makes up to {runs} runs ({cases} cases x {per_case}), more than "
            f"max_runs = {limit}; set max_runs = {runs} to allow them (roughly {cpu_h:.0f} "
            f"CPU-hours on the template plant and {size:.1f} GB of part files)"
        )


def parse_spec(data: Mapping[str, Any], name: str = "spec", source: str = "") -> SweepSpec:
    """Validate a spec's structure and values (scenes and plans: ``expand_cases``).

    Args:
        data: the parsed TOML.
        name: what to call the spec in messages (its file name).
        source: the TOML text, kept with the results.

    Raises:
        InputError: an unknown field, a missing field, or a bad value (named).
    """
    _check_fields(data, name)
    scenes = _strings(data, "scenes", name, ())
    if "worlds" in data:
        scenes = (*scenes, *_worlds(data["worlds"], name))
    plants = _strings(data, "plants", name, ("template",))
    adapt = _strings(data, "adapt", name, ("none",))
    directions = _directions(data["directions"], name)
    times, phases, phase_step = _push_times(data, name)
    magnitudes, bisection = _magnitudes(data, name)
    push_duration = _number(
        data.get("push_duration", 0.01),
        f"{name}: push_duration",
        minimum=0.0,
        strict=True,
        maximum=MAX_DURATION,
    )
    jitter = _number(data.get("jitter", 0.0), f"{name}: jitter", minimum=0.0, maximum=60.0)
    seeds = _seeds(data, name, jitter)
    time_limit = _number(
        data.get("time_limit", 600.0),
        f"{name}: time_limit",
        minimum=0.0,
        strict=True,
        maximum=86400.0,
    )
    settle = _settle(data, name)
    rrd = data.get("rrd", False)
    if not isinstance(rrd, bool):
        raise InputError(f"{name}: rrd: expected true or false, got {rrd!r}")
    replan = _replan(data, name)
    n_times = len(times if times is not None else phases or ())
    per_case = len(magnitudes) if magnitudes is not None else bisection.max_runs  # type: ignore[union-attr]  # _magnitudes gives one of the two
    _check_runs(
        data,
        name,
        len(scenes)
        * len(plants)
        * len(adapt)
        * len(directions)
        * n_times
        * len(seeds)
        * len(replan),
        per_case,
    )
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
        seeds=seeds,
        jitter=jitter,
        time_limit=time_limit,
        settle=settle,
        rrd=rrd,
        replan=replan,
        robot=_string(data, "robot", name, None),
        fapa_solver=_string(data, "fapa_solver", name, "default") or "default",
        mpc_solver=_string(data, "mpc_solver", name, "structured") or "structured",
        description=_string(data, "description", name, "") or "",
        source=source,
        name=name,
    )


def _replan(data: Mapping[str, Any], name: str) -> tuple[bool, ...]:
    """``replan``: true, false or a list of both (default [true])."""
    value = data.get("replan", [True])
    values = value if isinstance(value, list) else [value]
    if not values or not all(isinstance(v, bool) for v in values) or len(set(values)) < len(values):
        raise InputError(
            f"{name}: replan: expected true, false or a list of them without repeats, got {value!r}"
        )
    return tuple(values)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a spec file (see :func:`parse_spec`).

    Raises:
        InputError: missing or unreadable file, invalid TOML, or a bad field.
    """
    p = Path(path)
    data, text = checks.read_toml(p, "sweep spec")
    return parse_spec(data, name=p.name, source=text)
