"""The convex relaxation of a partial patch assignment, as an NLP problem of the relaxed form.

Footsteps already assigned keep their patch (14) and height. A footstep still
to assign, with options O, gets the rows of the convex hull of O's polygons
(the convex relaxation of the disjunction "in one of the patches of O", as in
Deits & Tedrake's mixed-integer footstep planning) and its height free in
[min z_O, max z_O]. Every completion of the assignment is a point of the
relaxation, with a cost at least the relaxation's deviation cost plus the
patch changes already decided.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import shapely

from fapa.adaptation.geometry import Geometry
from fapa.adaptation.problem import FapaProblem, Z


def hull_rows(geometry: Geometry, options: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals (R, 2) and offsets (R,) of the hull of the options' polygons.

    R is the NLP's number of patch rows (padded with 0 · p ≤ 1); a hull with
    more edges is replaced by its bounding box, or by no row at all when
    even that has too many. The hull is GEOS's, counter-clockwise.
    """
    rows = geometry.n_rows
    a, b = np.zeros((rows, 2)), np.ones(rows)
    patches = geometry.world.patches
    if len(options) == 1:
        p = patches[options[0]]
        a[: len(p.b)], b[: len(p.b)] = p.A, p.b
        return a, b
    pts = np.concatenate([patches[k].vertices for k in options])
    # (of a line through the points: the hull of its points, without a geometry per point)
    ring = shapely.get_coordinates(shapely.convex_hull(shapely.linestrings(pts))).tolist()
    area2 = sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in itertools.pairwise(ring))
    if area2 < 0.0:  # clockwise
        ring.reverse()
    if len(ring) - 1 > rows:
        (x0, y0), (x1, y1) = pts.min(axis=0).tolist(), pts.max(axis=0).tolist()
        ring = [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]
        if len(ring) - 1 > rows:
            return a, b
    for j, ((x0, y0), (x1, y1)) in enumerate(itertools.pairwise(ring)):
        ex, ey = x1 - x0, y1 - y0
        norm = math.sqrt(ex * ex + ey * ey)
        nx, ny = ey / norm, -ex / norm
        a[j, 0], a[j, 1], b[j] = nx, ny, nx * x0 + ny * y0
    return a, b


class Relaxation:
    """Builds the relaxed problems of one strategy's adaptations; hull rows cached."""

    def __init__(self, geometry: Geometry) -> None:
        self.geometry = geometry
        self._hulls: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}
        self._heights: dict[tuple[int, ...], tuple[float, float]] = {}

    def rows(self, options: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        key = tuple(sorted(options))
        hit = self._hulls.get(key)
        if hit is None:
            if len(self._hulls) > 4096:
                self._hulls.clear()
            hit = self._hulls[key] = hull_rows(self.geometry, key)
        return hit

    def heights(self, options: Sequence[int]) -> tuple[float, float]:
        """The lowest and highest of the options' heights [m]."""
        key = tuple(options)
        hit = self._heights.get(key)
        if hit is None:
            if len(self._heights) > 4096:
                self._heights.clear()
            zs = [self.geometry.world.patches[k].z for k in key]
            hit = self._heights[key] = (min(zs), max(zs))
        return hit

    def problem(
        self,
        problem: FapaProblem,
        options: Sequence[Sequence[int]],
        assigned: Sequence[int],
        guess: np.ndarray | None,
    ) -> FapaProblem:
        """The relaxation of ``problem`` with footsteps l+1 .. l+len(assigned) assigned.

        Args:
            problem: the adaptation (built with fixed heights).
            options: the patches each footstep l+1 .. l+F' may be assigned to
                (those of the assigned ones are not read).
            assigned: the patches of the first footsteps.
            guess: a decision vector to start from (clipped to the bounds).
        """
        n = problem.n
        lbx, ubx = problem.lbx.copy(), problem.ubx.copy()
        a = np.zeros((n - 1, self.geometry.n_rows, 2))
        b = np.ones((n - 1, self.geometry.n_rows))
        for i, opts in enumerate(options):
            chosen = (assigned[i],) if i < len(assigned) else opts
            a[i], b[i] = self.rows(chosen)
            if not problem.fixed[i]:
                lbx[Z * n + i + 1], ubx[Z * n + i + 1] = self.heights(chosen)
        values = dict(problem.values, patch_a=a, patch_b=b)
        x0 = problem.x0 if guess is None else guess
        return replace(problem, lbx=lbx, ubx=ubx, x0=np.clip(x0, lbx, ubx), values=values)
