"""The sweep spec: a TOML file, validated field by field (format: experiments/sweeps/README.md).

Unknown fields are refused; every error is an :class:`fapa.errors.InputError`
naming the spec and the field. What needs the scenes and plants (push times
against each plan) is checked by :func:`fapa.sweep.cases.expand_cases`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fapa.errors import InputError
from fapa.sweep.bisection import Bisection

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_FIELDS = frozenset(
    {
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


def is_number(v: object) -> bool:
    """Whether v is an int or a float (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(
    value: object, where: str, *, minimum: float | None = None, strict: bool = False
) -> float:
    if not is_number(value) or not math.isfinite(float(value)):  # type: ignore[arg-type]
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


def _check_fields(data: Mapping[str, Any], name: str) -> None:
    unknown = sorted(set(data) - _FIELDS)
    if unknown:
        raise InputError(
            f"{name}: unknown field(s) {', '.join(map(repr, unknown))}; "
            f"valid fields: {', '.join(sorted(_FIELDS))}"
        )
    for key in ("scenes", "directions"):
        if key not in data:
            raise InputError(f"{name}: {key}: missing (required)")


def _push_times(
    data: Mapping[str, Any], name: str
) -> tuple[tuple[float, ...] | None, tuple[float, ...] | None, int | None]:
    """``times``, or ``phases`` with their ``phase_step``: (times, phases, phase_step)."""
    if ("times" in data) == ("phases" in data):
        raise InputError(f"{name}: give exactly one of 'times' (push start times [s]) or 'phases'")
    if "times" in data:
        times = _numbers(data, "times", name, minimum=0.0)
        if "phase_step" in data:
            raise InputError(f"{name}: phase_step: only used with 'phases'")
        return times, None, None
    phases = _numbers(data, "phases", name, minimum=0.0)
    for i, p in enumerate(phases):
        if p >= 1.0:
            raise InputError(f"{name}: phases[{i}]: a phase is in [0, 1), got {p:g}")
    if "phase_step" not in data:
        raise InputError(f"{name}: phase_step: missing (the footstep index the phases refer to)")
    ps = data["phase_step"]
    if not isinstance(ps, int) or isinstance(ps, bool) or ps < 1:
        raise InputError(f"{name}: phase_step: expected a footstep index >= 1, got {ps!r}")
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
        return _numbers(data, "magnitudes", name, minimum=0.0), None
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
    lo = _number(b["lo"], f"{name}: bisection.lo", minimum=0.0)
    hi = _number(b["hi"], f"{name}: bisection.hi", minimum=0.0)
    tol = _number(b["tol"], f"{name}: bisection.tol", minimum=0.0, strict=True)
    if hi <= lo:
        raise InputError(f"{name}: bisection.hi: must be > lo ({lo:g}), got {hi:g}")
    return Bisection(lo, hi, tol)


def _seeds(data: Mapping[str, Any], name: str, jitter: float) -> tuple[int, ...]:
    raw = data.get("seeds", [0])
    if not isinstance(raw, list) or not raw:
        raise InputError(f"{name}: seeds: expected a non-empty list of integers, got {raw!r}")
    for i, s in enumerate(raw):
        if not isinstance(s, int) or isinstance(s, bool) or s < 0:
            raise InputError(f"{name}: seeds[{i}]: expected an integer >= 0, got {s!r}")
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
    return _number(raw, f"{name}: settle", minimum=0.0)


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
    plants = _strings(data, "plants", name, ("template",))
    adapt = _strings(data, "adapt", name, ("none",))
    directions = _directions(data["directions"], name)
    times, phases, phase_step = _push_times(data, name)
    magnitudes, bisection = _magnitudes(data, name)
    push_duration = _number(
        data.get("push_duration", 0.01), f"{name}: push_duration", minimum=0.0, strict=True
    )
    jitter = _number(data.get("jitter", 0.0), f"{name}: jitter", minimum=0.0)
    seeds = _seeds(data, name, jitter)
    time_limit = _number(
        data.get("time_limit", 600.0), f"{name}: time_limit", minimum=0.0, strict=True
    )
    settle = _settle(data, name)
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
        seeds=seeds,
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
