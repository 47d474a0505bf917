"""Which patches each adapted footstep can reach: a conservative prefilter of V-FAPA's options.

Footstep i lies in the kinematic region (12) of footstep i − 1, a polygon in
the frame of i − 1 contained in a disc (centre c, radius r per side). With the
yaw of footstep i − 1 in an interval of half-width h around θ_m (footstep l's
yaw and (12)'s yaw bound per step), the region's centre lies within |c| h of
R(θ_m) c (a chord is shorter than its arc), so footstep i is within
r + |c| h of p_{i−1} + R(θ_m) c, and within the region's reach of p_{i−1}.
An option survives when some place footstep i − 1 can be (a point when it is
known, else any point of one of its surviving options) passes both tests and
a height change within (12); patches are bounded by circles for the pairs.
The pair tests are kept (:class:`Reachable`), and a backward pass drops
options from which no option of the next footstep is reachable. Every test
only ever over-approximates the reachable set: no feasible assignment is
dropped. The pair tests run as a numba-compiled loop (the first search at a
footstep makes them, right after a push).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from fapa.adaptation.geometry import CHECK_TOL, Geometry
from fapa.adaptation.problem import TH, FapaProblem, X, Y, Z


@dataclass(frozen=True)
class _Disc:
    """A disc containing one side's kinematic region: centre (2,), its norm and radius [m]."""

    centre: np.ndarray
    offset: float
    radius: float


def _disc(region: np.ndarray) -> _Disc:
    c = region.mean(axis=0)
    radius = float(np.max(np.linalg.norm(region - c, axis=1)))
    return _Disc(c, float(np.linalg.norm(c)), radius)


@njit(cache=True)
def _pairs(
    prevs: np.ndarray,
    ks: np.ndarray,
    heights: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    patch_dist: np.ndarray,
    shift: np.ndarray,
    radius: float,
    reach: float,
    dz_low: float,
    dz_high: float,
    tol: float,
) -> np.ndarray:  # pragma: no cover  (compiled; tested through Reach.filter)
    """(|prevs|, |ks|): the height, distance and disc tests of each pair of patches."""
    out = np.zeros((len(prevs), len(ks)), dtype=np.bool_)
    for i in range(len(prevs)):
        a = prevs[i]
        for j in range(len(ks)):
            k = ks[j]
            dz = heights[k] - heights[a]
            if dz < dz_low - tol or dz > dz_high + tol or patch_dist[a, k] > reach + tol:
                continue
            dx = centres[k, 0] - centres[a, 0] - shift[0]
            dy = centres[k, 1] - centres[a, 1] - shift[1]
            out[i, j] = math.sqrt(dx * dx + dy * dy) - radii[k] - radii[a] <= radius + tol
    return out


@dataclass(frozen=True)
class _Where:
    """Where footstep i − 1 can be: a known point or any point of some patches."""

    point: np.ndarray | None  # (3,) x, y, z
    patches: tuple[int, ...]
    yaw: float  # middle of its yaw interval [rad]
    half: float  # half-width of its yaw interval [rad]


@dataclass(frozen=True)
class Reachable:
    """What the prefilter leaves.

    Attributes:
        options: the patches each footstep l+1 .. l+F' may still use.
        links: per pair of consecutive footsteps (i, i+1), (|options[i]|,
            |options[i+1]|) whether footstep i+1 on that patch can follow
            footstep i on this one.
    """

    options: list[list[int]]
    links: list[np.ndarray]

    @functools.cached_property
    def completions(self) -> list[np.ndarray]:
        """Per footstep, the number of reachable continuations from each of its options."""
        counts = [np.ones(len(self.options[-1]))] if self.options else []
        for m in reversed(self.links):
            counts.insert(0, m.astype(float) @ counts[0])
        return counts


class Reach:
    """The reachability prefilter of one robot and world."""

    def __init__(self, geometry: Geometry) -> None:
        self.geometry = geometry
        robot = geometry.robot
        self.discs = {side: _disc(robot.region_for(side)) for side in ("left", "right")}
        self.centres = np.array([p.centroid for p in geometry.world.patches])
        self.radii = np.array(
            [
                float(np.max(np.linalg.norm(p.vertices - p.centroid, axis=1)))
                for p in geometry.world.patches
            ]
        )
        self._from_patches(
            _Where(None, (0,), 0.0, 0.0),
            np.zeros(1, dtype=np.int64),
            np.zeros(1, dtype=np.int64),
            "left",
        )  # compile (or load) now

    def filter(self, problem: FapaProblem, options: list[list[int]]) -> Reachable:
        """The options of each footstep l+1 .. l+F' that a kinematically valid subplan can use.

        Footsteps fixed by (20) keep their single option. A footstep may be
        left with none: then no assignment is feasible.
        """
        b = self.geometry.robot.bounds
        sides = [f.side for f in problem.current_subplan]
        theta0 = float(problem.current[0, TH])
        prev = _Where(problem.current[0, [X, Y, Z]], (), theta0, 0.0)
        out: list[list[int]] = []
        links: list[np.ndarray] = []
        for i, opts in enumerate(options):
            ks = np.asarray(opts, dtype=np.int64)
            if problem.fixed[i]:
                m = np.ones((1, len(ks)), dtype=bool)
            elif prev.point is not None:
                m = self._from_point(prev, ks, sides[i + 1])[None, :]
            else:  # (none when the previous footstep has no option left)
                prevs = np.asarray(prev.patches, dtype=np.int64)
                m = self._from_patches(prev, prevs, ks, sides[i + 1])
            keep = np.any(m, axis=0)
            out.append([int(k) for k in ks[keep]])
            if i:
                links.append(m[:, keep])
            lo = prev.yaw - prev.half + b.dtheta.low
            hi = prev.yaw + prev.half + b.dtheta.high
            if problem.fixed[i]:
                cur = problem.current[i + 1]
                prev = _Where(cur[[X, Y, Z]], (), float(cur[TH]), 0.0)
            else:
                prev = _Where(None, tuple(out[i]), 0.5 * (lo + hi), 0.5 * (hi - lo))
        for i in range(len(out) - 2, -1, -1):  # backward: each option must lead on
            keep = np.any(links[i], axis=1)
            out[i] = [k for k, ok in zip(out[i], keep, strict=True) if ok]
            links[i] = links[i][keep]
            if i:
                links[i - 1] = links[i - 1][:, keep]
        return Reachable(out, links)

    def _shift(self, prev: _Where, side: str) -> tuple[np.ndarray, float]:
        """Centre offset R(θ_m) c [m] and radius r + |c| h [m] of the region's disc."""
        disc = self.discs[side]
        c, s = math.cos(prev.yaw), math.sin(prev.yaw)
        cx, cy = disc.centre
        radius = disc.radius + disc.offset * min(prev.half, math.pi)
        return np.array([c * cx - s * cy, s * cx + c * cy]), radius

    def _from_point(self, prev: _Where, ks: np.ndarray, side: str) -> np.ndarray:
        """Which patches ks a footstep of ``side`` can reach from a known footstep."""
        assert prev.point is not None
        geo, b, tol = self.geometry, self.geometry.robot.bounds, CHECK_TOL
        shift, radius = self._shift(prev, side)
        dz = geo.heights[ks] - prev.point[2]
        return (
            (dz >= b.dz.low - tol)
            & (dz <= b.dz.high + tol)
            & (geo.distances(prev.point[:2], ks) <= geo.reach + tol)
            & (geo.distances(prev.point[:2] + shift, ks) <= radius + tol)
        )

    def _from_patches(
        self, prev: _Where, prevs: np.ndarray, ks: np.ndarray, side: str
    ) -> np.ndarray:
        """(|prevs|, |ks|): which patches ks a footstep of ``side`` can reach from anywhere
        on each patch of prevs."""
        geo, b = self.geometry, self.geometry.robot.bounds
        shift, radius = self._shift(prev, side)
        return _pairs(
            prevs,
            ks,
            geo.heights,
            self.centres,
            self.radii,
            geo.patch_dist,
            shift,
            radius,
            geo.reach,
            b.dz.low,
            b.dz.high,
            CHECK_TOL,
        )
