"""Pushes: a start time, a magnitude as an acceleration, a direction and a duration.

On the template plant a push is a CoM acceleration held for its duration; on a
full-body plant it is the force mass × acceleration on the base, so a push
means the same velocity change on both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fapa.errors import InputError

MAX_TIME = 3600.0
"""Latest push start time [s]."""
MAX_MAGNITUDE = 1e6
"""Largest push magnitude [m/s²]."""
MAX_DURATION = 10.0
"""Longest push [s]."""

PUSH_FORMAT = (
    "T:A:DX,DY,DZ[:DUR]  (start [s], magnitude [m/s²], direction, duration [s], default 0.01)"
)


@dataclass(frozen=True)
class Push:
    """One push.

    Attributes:
        t: start time [s].
        magnitude: acceleration magnitude [m/s²] (≥ 0).
        direction: unit vector (3,) in the world frame.
        duration: how long it acts [s] (> 0).
    """

    t: float
    magnitude: float
    direction: tuple[float, float, float]
    duration: float = 0.01

    @property
    def acceleration(self) -> np.ndarray:
        """Acceleration vector (3,) [m/s²]."""
        return self.magnitude * np.asarray(self.direction)

    @property
    def t_end(self) -> float:
        """End time [s]."""
        return self.t + self.duration

    def overlap(self, t0: float, t1: float) -> float:
        """Time [s] of [t0, t1] during which the push acts."""
        return max(0.0, min(t1, self.t_end) - max(t0, self.t))

    def spec(self) -> str:
        """The push as a command-line spec."""
        d = ",".join(f"{c:g}" for c in self.direction)
        return f"{self.t:g}:{self.magnitude:g}:{d}:{self.duration:g}"


def make_push(t: float, magnitude: float, direction: object, duration: float = 0.01) -> Push:
    """A validated push; the direction is normalised.

    Raises:
        InputError: non-finite values, a start time, magnitude or duration
            outside [0, MAX_TIME], [0, MAX_MAGNITUDE], (0, MAX_DURATION], or a
            zero direction.
    """
    try:
        d = np.asarray(direction, dtype=float).reshape(3)
    except (TypeError, ValueError) as exc:
        raise InputError(f"push direction must be three numbers, got {direction!r}") from exc
    vals = [t, magnitude, duration, *d]
    if not all(math.isfinite(v) for v in vals):
        raise InputError(
            f"push values must be finite, got t={t}, A={magnitude}, dir={d}, dur={duration}"
        )
    if not 0.0 <= t <= MAX_TIME:
        raise InputError(f"push start time must be in [0, {MAX_TIME:g}] s, got {t}")
    if not 0.0 <= magnitude <= MAX_MAGNITUDE:
        raise InputError(f"push magnitude must be in [0, {MAX_MAGNITUDE:g}] m/s², got {magnitude}")
    if not 0.0 < duration <= MAX_DURATION:
        raise InputError(f"push duration must be in (0, {MAX_DURATION:g}] s, got {duration}")
    scale = float(np.max(np.abs(d)))
    if scale == 0.0:
        raise InputError("push direction must not be zero")
    u = (d / scale) / float(np.linalg.norm(d / scale))  # scaled first: no overflow
    return Push(
        float(t), float(magnitude), (float(u[0]), float(u[1]), float(u[2])), float(duration)
    )


def parse_push(spec: str) -> Push:
    """Parse ``T:A:DX,DY,DZ[:DUR]``.

    Raises:
        InputError: the spec does not follow the format (the message shows it).
    """
    parts = spec.strip().split(":")
    if len(parts) not in (3, 4):
        raise InputError(f"bad push {spec!r}; expected {PUSH_FORMAT}")
    try:
        t = float(parts[0])
        a = float(parts[1])
        d = [float(c) for c in parts[2].split(",")]
        dur = float(parts[3]) if len(parts) == 4 else 0.01
    except ValueError as exc:
        raise InputError(f"bad push {spec!r}; expected {PUSH_FORMAT}") from exc
    if len(d) != 3:
        raise InputError(f"bad push {spec!r}: direction needs 3 components; expected {PUSH_FORMAT}")
    try:
        return make_push(t, a, d, dur)
    except InputError as exc:
        raise InputError(f"bad push {spec!r}: {exc}; expected {PUSH_FORMAT}") from exc


def acceleration_at(pushes: tuple[Push, ...] | list[Push], t0: float, t1: float) -> np.ndarray:
    """Mean push acceleration (3,) [m/s²] over [t0, t1]."""
    acc = np.zeros(3)
    if t1 <= t0:
        return acc
    for p in pushes:
        ov = p.overlap(t0, t1)
        if ov > 0.0:
            acc += p.acceleration * (ov / (t1 - t0))
    return acc
