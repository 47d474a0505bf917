"""Swing-sole terrain clearance: the sole moves over higher terrain only once above it."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from fapa.kinematics import SoleReference
from fapa.swing import SwingState
from fapa.world import Block


@dataclass(frozen=True)
class ClearanceOptions:
    """Terrain clearance of the swing sole (see :class:`SwingClearance`).

    Attributes:
        margin: horizontal distance kept from terrain higher than the sole [m].
        clearance: height above such terrain the sole needs before it moves over it [m].
        brake: time over which the pace of the horizontal motion goes from the
            reference's to a stop, and back [s]: the sole decelerates before it
            would reach the blocked footprint instead of stopping in one tick
            (the whole-body controller would turn a step in the swing velocity
            into a jerk on the stance foot).
        catch_up: time constant at which the held-back sole closes its lag behind
            the reference once free [s].
        max_pace: fastest pace of the horizontal motion while it catches up, in
            times the reference's [-].
    """

    margin: float = 0.015
    clearance: float = 0.005
    brake: float = 0.1
    catch_up: float = 0.1
    max_pace: float = 2.0


def _overlap(
    c1: np.ndarray, h1: np.ndarray, yaw1: float, c2: np.ndarray, h2: np.ndarray, yaw2: float
) -> bool:
    """Whether two rectangles (centre (2,), half sizes (2,), yaw) overlap (separating axes).

    Scalar arithmetic: this runs a few times per tick on every nearby block.
    """
    ca, sa, cb, sb = math.cos(yaw1), math.sin(yaw1), math.cos(yaw2), math.sin(yaw2)
    axes = ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb))  # the x and y axes of both
    dx, dy = float(c2[0] - c1[0]), float(c2[1] - c1[1])
    a1, b1, a2, b2 = float(h1[0]), float(h1[1]), float(h2[0]), float(h2[1])
    for ux, uy in axes:
        r1 = abs(ca * ux + sa * uy) * a1 + abs(-sa * ux + ca * uy) * b1
        r2 = abs(cb * ux + sb * uy) * a2 + abs(-sb * ux + cb * uy) * b2
        if abs(dx * ux + dy * uy) > r1 + r2:
            return False
    return True


class SwingClearance:
    """Keeps the swing sole from moving into terrain it has not yet risen above.

    The gait generator's swing reference moves the sole horizontally and
    vertically at the same time, whatever the terrain: lifting off close to
    the riser of a higher block, the toe strikes the riser before the sole
    is above it. This filter replays the horizontal part (x, y, yaw) of the
    reference on a clock of its own, whose pace (reference ticks per tick)
    brakes to a stop before the sole footprint, grown by ``margin``, would
    reach terrain higher than the terrain under the sole and less than
    ``clearance`` below the sole's reference height, and, once free, speeds
    up again (at most ``max_pace``) until it has caught up with the
    reference; the pace changes by at most one control period over
    ``brake`` per tick. The vertical reference, the landing point and the
    swing duration are unchanged; on terrain that never blocks the sole the
    output is the reference itself.

    Args:
        blocks: terrain blocks (``x, y, lx, ly, z`` [m], optional ``yaw`` [rad]).
        sole_length: sole rectangle length [m].
        sole_width: sole rectangle width [m].
        options: margins and catch-up rates.
        dt: control period [s].
    """

    def __init__(
        self,
        blocks: Iterable[Block],
        sole_length: float,
        sole_width: float,
        options: ClearanceOptions | None = None,
        dt: float = 0.01,
    ) -> None:
        self.options = options if options is not None else ClearanceOptions()
        self._dt = dt
        self._blocks = [
            (
                np.array([float(b.x), float(b.y)]),
                0.5 * np.array([float(b.lx), float(b.ly)]),
                float(b.yaw),
                float(b.z),
            )
            for b in blocks
        ]
        self._half = 0.5 * np.array([sole_length, sole_width])
        # bounding circles of the blocks: only those near a footprint are tested exactly
        self._centres = np.array([c for c, _, _, _ in self._blocks]).reshape(-1, 2)
        self._radii = np.array([float(np.hypot(*h)) for _, h, _, _ in self._blocks])
        self._history: list[tuple[np.ndarray, float, np.ndarray, float]] = []
        self._clock = 0.0
        self._pace = 1.0
        self.held_ticks = 0
        """Ticks the horizontal motion braked or stood still, over the filter's life."""

    def height_under(self, xy: np.ndarray, yaw: float, grow: float = 0.0) -> float:
        """Highest terrain under a sole footprint grown by ``grow`` [m] (−inf if none)."""
        half = self._half + grow
        near = np.hypot(*(self._centres - xy).T) <= self._radii + float(np.hypot(*half))
        heights = [
            z
            for k in np.flatnonzero(near)
            for c, h, byaw, z in (self._blocks[k],)
            if _overlap(xy, half, yaw, c, h, byaw)
        ]
        return max(heights) if heights else -math.inf

    def start(self, lift_off: SwingState) -> None:
        """Begin a swing from the sole reference at lift-off."""
        self._history = [(lift_off.position[:2].copy(), lift_off.yaw, np.zeros(2), 0.0)]
        self._clock = 0.0
        self._pace = 1.0

    @property
    def lag(self) -> float:
        """How far the filtered sole is behind the reference [control ticks]."""
        return len(self._history) - 1 - self._clock if self._history else 0.0

    @property
    def gap(self) -> float:
        """Horizontal distance between the filtered sole and the reference [m]."""
        if not self._history:
            return 0.0
        return float(np.linalg.norm(self._at(self._clock)[0] - self._history[-1][0]))

    def _at(self, clock: float) -> tuple[np.ndarray, float, np.ndarray, float]:
        """The reference at ``clock`` [ticks]; past the last tick, extrapolated at its velocity."""
        last = len(self._history) - 1
        if clock >= last:
            p, y, v, w = self._history[last]
            ahead = (clock - last) * self._dt
            return p + ahead * v, y + ahead * w, v, w
        k = int(clock)
        f = clock - k
        (p0, y0, v0, w0), (p1, y1, v1, w1) = self._history[k], self._history[k + 1]
        return p0 + f * (p1 - p0), y0 + f * (y1 - y0), v0 + f * (v1 - v0), w0 + f * (w1 - w0)

    def _blocked(self, clock: float, height: float) -> bool:
        """Whether the footprint at ``clock`` would reach higher terrain it is not above."""
        o = self.options
        xy, yaw, _, _ = self._at(self._clock)
        nxy, nyaw, _, _ = self._at(clock)
        ahead = self.height_under(nxy, nyaw, o.margin)
        return ahead > self.height_under(xy, yaw) + 1e-4 and ahead > height - o.clearance

    def _next_pace(self, now: int, height: float) -> float:
        """The pace of this tick: it brakes unless a stop from a higher pace stays clear."""
        o = self.options
        step = self._dt / o.brake  # largest pace change per tick
        lag = now - self._clock
        wanted = min(o.max_pace, 1.0 + lag * self._dt / o.catch_up)
        pace = min(max(wanted, self._pace - step), self._pace + step)
        # the clock's advance over this tick and a stop braked from the next one
        stop = pace + pace * pace / (2.0 * step)
        if pace > 0.0 and self._blocked(self._clock + stop, height):
            self.held_ticks += 1
            return max(0.0, self._pace - step)
        return pace

    def step(self, ref: SwingState) -> SoleReference:
        """The sole reference to track this tick, from the gait generator's swing reference."""
        if not self._history:
            self.start(ref)
        self._history.append(
            (ref.position[:2].copy(), ref.yaw, ref.velocity[:2].copy(), ref.yaw_rate)
        )
        now = len(self._history) - 1
        height = float(ref.position[2])
        pace = self._next_pace(now, height)
        clock = min(self._clock + pace, float(now))
        if clock > self._clock and self._blocked(clock, height):
            clock, pace = self._clock, 0.0  # braking was not enough: stand still
        if clock >= now - 1e-9:
            clock, pace = float(now), min(pace, 1.0)  # caught up: the reference itself
        self._clock, self._pace = clock, pace
        xy, yaw, vxy, wz = self._at(clock)
        position = np.array([xy[0], xy[1], ref.position[2]])
        velocity = np.array([pace * vxy[0], pace * vxy[1], ref.velocity[2]])
        return SoleReference(position, yaw, velocity, pace * wz)
