"""What FAPA precomputes of the robot and the world: kinematic rows, patches, reach.

The distances of a point to many patches at once (the search's estimates and
bounds, the reachability prefilter) run as a numba-compiled loop over a
table of the patches' rows and edges: the same arithmetic as
:meth:`ConvexPolygon.nearest`, without a Python call per patch and edge.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from shapely.geometry import Polygon

from fapa.adaptation.problem import FapaProblem, Z
from fapa.plan import Footstep
from fapa.robot import RobotParams
from fapa.world import Patch, World

log = logging.getLogger(__name__)

CHECK_TOL = 1e-6
"""Tolerance of the independent checks of (12)–(14) and (13) [m, rad, s]."""


@dataclass(frozen=True, eq=False)
class ConvexPolygon:
    """A patch's polygon with what the nearest-point queries need.

    As plain floats: a handful of values, where numpy costs more than it saves.
    """

    rows: tuple[tuple[float, float, float], ...]  # (a_x, a_y, b): outward a · p ≤ b
    edges: tuple[tuple[float, float, float, float, float], ...]  # v_i, v_{i+1} − v_i, its |·|²
    centroid: np.ndarray  # (2,)

    @classmethod
    def of(cls, patch: Patch) -> ConvexPolygon:
        v0 = np.asarray(patch.vertices, dtype=float)
        e = np.roll(v0, -1, axis=0) - v0
        sq = np.einsum("ij,ij->i", e, e)
        rows = tuple(
            (float(a[0]), float(a[1]), float(b)) for a, b in zip(patch.A, patch.b, strict=True)
        )
        edges = tuple(
            (float(v[0]), float(v[1]), float(d[0]), float(d[1]), float(q))
            for v, d, q in zip(v0, e, sq, strict=True)
        )
        return cls(rows, edges, patch.centroid)

    def nearest(self, p: np.ndarray) -> tuple[np.ndarray, float]:
        """The nearest point of the polygon to p (p itself inside) and its distance [m]."""
        px, py = float(p[0]), float(p[1])
        if all(ax * px + ay * py <= b for ax, ay, b in self.rows):
            return p, 0.0
        best, bx, by = math.inf, px, py
        for x0, y0, ex, ey, sq in self.edges:
            s = min(max(((px - x0) * ex + (py - y0) * ey) / sq, 0.0), 1.0)
            cx, cy = x0 + s * ex, y0 + s * ey
            dx, dy = cx - px, cy - py
            d = math.sqrt(dx * dx + dy * dy)  # (as _distances: hypot may differ by an ulp)
            if d < best:
                best, bx, by = d, cx, cy
        return np.array([bx, by]), best


class _PatchTable:
    """Every patch's rows (a_x, a_y, b) and edges (x0, y0, e_x, e_y, |e|²), padded to R."""

    def __init__(self, polygons: Sequence[ConvexPolygon], rows: int) -> None:
        n = len(polygons)
        self.rows = np.zeros((n, rows, 3))
        self.edges = np.zeros((n, rows, 5))
        self.n_rows = np.array([len(p.rows) for p in polygons], dtype=np.int64)
        self.n_edges = np.array([len(p.edges) for p in polygons], dtype=np.int64)
        for k, poly in enumerate(polygons):
            self.rows[k, : len(poly.rows)] = poly.rows
            self.edges[k, : len(poly.edges)] = poly.edges


@njit(cache=True)
def _distances(
    px: float,
    py: float,
    patches: np.ndarray,
    rows: np.ndarray,
    edges: np.ndarray,
    n_rows: np.ndarray,
    n_edges: np.ndarray,
) -> np.ndarray:  # pragma: no cover  (compiled; tested through Geometry.distances)
    out = np.empty(len(patches))
    for j in range(len(patches)):
        k = patches[j]
        inside = True
        for r in range(n_rows[k]):
            if rows[k, r, 0] * px + rows[k, r, 1] * py > rows[k, r, 2]:
                inside = False
                break
        if inside:
            out[j] = 0.0
            continue
        best = np.inf
        for r in range(n_edges[k]):
            x0, y0, ex, ey, sq = edges[k, r]
            s = min(max(((px - x0) * ex + (py - y0) * ey) / sq, 0.0), 1.0)
            dx, dy = x0 + s * ex - px, y0 + s * ey - py
            d = math.sqrt(dx * dx + dy * dy)
            if d < best:
                best = d
        out[j] = best
    return out


def _kinematic_rows(robot: RobotParams, side: str) -> tuple[np.ndarray, np.ndarray]:
    """Inward unit normals and offsets n·v of the kinematic region (12) of a side."""
    v = robot.region_for(side)
    e = np.roll(v, -1, axis=0) - v
    nrm = np.stack([-e[:, 1], e[:, 0]], axis=1)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    return nrm, np.einsum("ij,ij->i", nrm, v)


def _patch_distances(world: World) -> np.ndarray:
    """Distances [m] between the patches' polygons, (R, R)."""
    polys = [Polygon(p.vertices) for p in world.patches]
    n = len(polys)
    d = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            d[i, j] = d[j, i] = polys[i].distance(polys[j])
    return d


class Geometry:
    """The kinematic region (12) per side and the world's patches, precomputed.

    Attributes:
        kin: per side, the inward unit normals (K, 2) and offsets (K,) of (12).
        n_kin: K, rows of the kinematic region.
        reach: farthest point of the kinematic region from the previous footstep [m].
        n_rows: most edges of a patch (rows of (14) per footstep).
        xy_lo, xy_hi: a box around the world, bounds of the footstep positions [m].
        z_lo, z_hi: bounds of the footstep heights [m].
        n_options: 1 + most patches adjacent to one (patch choices per footstep).
        patch_dist: (R, R) distances between patches [m].
        polygons: each patch's polygon.
        heights: (R,) each patch's height [m].
        kin_rows, patch_rows: the same data as plain floats, for the checks.
    """

    def __init__(self, robot: RobotParams, world: World) -> None:
        self.robot = robot
        self.world = world
        self.kin = {side: _kinematic_rows(robot, side) for side in ("left", "right")}
        self.n_kin = int(np.asarray(robot.kinematic_region).shape[0])
        self.reach = float(np.max(np.linalg.norm(robot.kinematic_region, axis=1)))
        self.n_rows = max(len(p.b) for p in world.patches)
        verts = np.concatenate([p.vertices for p in world.patches])
        self.xy_lo = verts.min(axis=0) - 1.0
        self.xy_hi = verts.max(axis=0) + 1.0
        zs = [p.z for p in world.patches]
        self.z_lo, self.z_hi = min(zs) - 1.0, max(zs) + 1.0
        self.n_options = 1 + max((len(a) for a in world.adjacency), default=0)
        self.patch_dist = _patch_distances(world)
        self.polygons = [ConvexPolygon.of(p) for p in world.patches]
        self.heights = np.array(zs, dtype=float)
        self._table = _PatchTable(self.polygons, self.n_rows)
        self.distances(np.zeros(2), np.zeros(1, dtype=np.int64))  # compile (or load) now
        # Plain floats: a handful of values, where numpy costs more than it saves.
        self.kin_rows = {
            side: ([tuple(map(float, r)) for r in nrm], [float(o) for o in off])
            for side, (nrm, off) in self.kin.items()
        }
        self.patch_rows = [
            (
                float(p.z),
                [(float(a[0]), float(a[1]), float(bb)) for a, bb in zip(p.A, p.b, strict=True)],
            )
            for p in world.patches
        ]
        self._patch_memo: dict[tuple[float, float, float], int] = {}

    def distances(self, p: np.ndarray, patches: np.ndarray) -> np.ndarray:
        """The distance [m] of the point p (2,) to each of the patches' polygons (indices,
        int64): :meth:`ConvexPolygon.nearest`'s, for many patches at once."""
        t = self._table
        return _distances(float(p[0]), float(p[1]), patches, t.rows, t.edges, t.n_rows, t.n_edges)

    def patch_of(self, f: Footstep) -> int:
        """The patch of a footstep (the one containing it at its height)."""
        key = (f.x, f.y, f.z)
        hit = self._patch_memo.get(key)
        if hit is not None:
            return hit
        if len(self._patch_memo) > 4096:
            self._patch_memo.clear()
        self._patch_memo[key] = k = self._find_patch(f)
        return k

    def _find_patch(self, f: Footstep) -> int:
        p = self.world.patch_at(np.array([f.x, f.y]), z=f.z, tol=1e-6)
        if p is None:
            p = self.world.nearest_patch(np.array([f.x, f.y]), z=f.z)
            log.debug("footstep at (%.3f, %.3f, %.3f) is off its patch", f.x, f.y, f.z)
        return p.index

    def unreachable(self, problem: FapaProblem, patches: Sequence[int] | None = None) -> str:
        """Why a patch sequence admits no kinematically valid subplan ('' if it may).

        A height change outside the bounds (12), or consecutive patches (the
        first: the current footstep) farther apart than the kinematic region
        reaches.
        """
        b = self.robot.bounds
        prev_z = problem.current[0, Z]
        prev_xy = problem.current[0, :2]
        prev_patch = -1
        for i, kk in enumerate(problem.patches if patches is None else patches):
            patch = self.world.patches[kk]
            z = problem.current[i + 1, Z] if problem.fixed[i] else patch.z
            dz = z - prev_z
            if not b.dz.contains(dz, CHECK_TOL):
                return f"height change {dz:+.3f} m to patch {kk} (footstep {problem.l + i + 1})"
            if prev_patch < 0:
                reach = self.polygons[kk].nearest(prev_xy)[1]
            else:
                reach = float(self.patch_dist[prev_patch, kk])
            if reach > self.reach + CHECK_TOL:
                return f"patch {kk} out of reach (footstep {problem.l + i + 1})"
            prev_z, prev_patch = z, kk
        return ""
