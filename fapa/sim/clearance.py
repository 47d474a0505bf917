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
        catch_up: the held-back sole rejoins the reference over this many times
            the time it was held [-] (its pace then peaks at 1 + 1.5 / catch_up
            times the reference's).
    """

    margin: float = 0.015
    clearance: float = 0.005
    catch_up: float = 5.0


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
    reference on a clock of its own, which stops while the sole footprint,
    grown by ``margin``, would reach terrain higher than the terrain under
    the sole and less than ``clearance`` below the sole's reference height,
    and runs up to ``max_rate`` times faster afterwards until it has caught
    up with the reference. The vertical reference, the landing point and the
    swing duration are unchanged; on terrain that never blocks the sole the
    output is the reference itself.

    Args:
        blocks: terrain blocks (``x, y, lx, ly, z`` [m], optional ``yaw`` [rad]).
        sole_length: sole rectangle length [m].
        sole_width: sole rectangle width [m].
        options: margins and catch-up rates.
    """

    def __init__(
        self,
        blocks: Iterable[Block],
        sole_length: float,
        sole_width: float,
        options: ClearanceOptions | None = None,
    ) -> None:
        self.options = options if options is not None else ClearanceOptions()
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
        self._release: tuple[int, float, float] | None = None
        self._holding = False
        self.held_ticks = 0
        """Ticks the horizontal motion was held, over the filter's life."""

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
        self._release = None
        self._holding = False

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
        k = min(int(clock), len(self._history) - 1)
        if k == len(self._history) - 1:
            return self._history[k]
        f = clock - k
        (p0, y0, v0, w0), (p1, y1, v1, w1) = self._history[k], self._history[k + 1]
        return p0 + f * (p1 - p0), y0 + f * (y1 - y0), v0 + f * (v1 - v0), w0 + f * (w1 - w0)

    def _unmoved(self, clock: float) -> float:
        """The clock moved on over the references that did not move the held sole.

        While the reference stands still horizontally (the lift before a step
        up), holding the sole withholds nothing: those ticks add no lag.
        """
        xy, yaw, _, _ = self._at(clock)
        k = math.ceil(clock)
        while k < len(self._history) and self._history[k][1] == yaw:
            if not (self._history[k][0] == xy).all():
                break
            clock = float(k)
            k += 1
        return clock

    def _catch_up(self, now: int) -> tuple[float, float]:
        """Clock and pace at tick ``now``: a smoothstep takes the lag of the release to 0."""
        if self._release is None:
            return float(now), 1.0
        start, lag, span = self._release
        u = min(max((now - start) / span, 0.0), 1.0)
        if u >= 1.0:
            self._release = None
            return float(now), 1.0
        smooth = u * u * (3.0 - 2.0 * u)
        pace = 1.0 + lag * 6.0 * u * (1.0 - u) / span
        return now - lag * (1.0 - smooth), pace

    def _blocked(self, clock: float, height: float) -> bool:
        o = self.options
        xy, yaw, _, _ = self._at(self._clock)
        nxy, nyaw, _, _ = self._at(clock)
        ahead = self.height_under(nxy, nyaw, o.margin)
        return ahead > self.height_under(xy, yaw) + 1e-4 and ahead > height - o.clearance

    def step(self, ref: SwingState) -> SoleReference:
        """The sole reference to track this tick, from the gait generator's swing reference."""
        if not self._history:
            self.start(ref)
        self._history.append(
            (ref.position[:2].copy(), ref.yaw, ref.velocity[:2].copy(), ref.yaw_rate)
        )
        now = len(self._history) - 1
        height = float(ref.position[2])
        if self._holding:
            self._clock = self._unmoved(self._clock)
        if self._holding and not self._blocked(self._clock + 1.0, height):
            # free again: rejoin the reference smoothly
            lag = now - self._clock
            self._release = (now - 1, lag, max(1.0, self.options.catch_up * lag))
            self._holding = False
        if self._holding:
            clock, pace = self._clock, 0.0
        else:
            clock, pace = self._catch_up(now)
            if self._blocked(clock, height):
                self._holding, self._release = True, None
                clock, pace = self._clock, 0.0
        if self._holding:
            self.held_ticks += 1
        self._clock = clock
        xy, yaw, vxy, wz = self._at(clock)
        position = np.array([xy[0], xy[1], ref.position[2]])
        velocity = np.array([pace * vxy[0], pace * vxy[1], ref.velocity[2]])
        return SoleReference(position, yaw, velocity, pace * wz)
