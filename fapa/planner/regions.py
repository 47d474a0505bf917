"""Convex polygons for footstep placement: half-plane clipping and nearest points.

A footstep's centre is admissible where its reduced patch (shrunk by a margin)
meets the kinematic region (12) of the previous footstep; both are convex, so
their intersection is a convex polygon computed by clipping one with the
half-planes of the other (Sutherland–Hodgman). Polygons are (V, 2) arrays of
counter-clockwise vertices [m].
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fapa.plan import Footstep, rotation
from fapa.robot import RobotParams
from fapa.world import Z_TOL, Block, Patch, World

_EPS = 1e-12


def halfplanes(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals A (V, 2) and offsets b (V,) of a CCW convex polygon: A p <= b inside."""
    edges = np.concatenate([vertices[1:], vertices[:1]]) - vertices
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return normals, np.sum(normals * vertices, axis=1)


def clip(vertices: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The part of a convex polygon where ``A p <= b`` (possibly empty: shape (0, 2))."""
    pts = [tuple(v) for v in vertices]
    for a, c in zip(A, b, strict=True):
        if not pts:
            break
        out: list[tuple[float, float]] = []
        n = len(pts)
        for i in range(n):
            p, q = pts[i], pts[(i + 1) % n]
            sp = a[0] * p[0] + a[1] * p[1] - c
            sq = a[0] * q[0] + a[1] * q[1] - c
            if sp <= 0.0:
                out.append(p)
            if (sp < 0.0 < sq) or (sq < 0.0 < sp):
                u = sp / (sp - sq)
                out.append((p[0] + u * (q[0] - p[0]), p[1] + u * (q[1] - p[1])))
        pts = out
    if len(pts) < 3:
        return np.zeros((0, 2))
    poly = np.array(pts)
    # A vertex on a clipping line comes out twice: drop zero-length edges.
    keep = np.linalg.norm(poly - np.roll(poly, 1, axis=0), axis=1) > _EPS
    poly = poly[keep]
    if len(poly) < 3:
        return np.zeros((0, 2))
    x, y = poly[:, 0], poly[:, 1]
    if 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)) < _EPS:
        return np.zeros((0, 2))
    return poly


def nearest_points(vertices: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The points of a convex polygon nearest to each target, and their distances [m].

    Args:
        vertices: (V ≥ 3, 2) CCW convex polygon.
        targets: (N, 2) points.

    Returns:
        (N, 2) nearest points (the target itself when inside) and (N,) distances.
    """
    A, b = halfplanes(vertices)
    inside = np.all(targets @ A.T <= b[None, :], axis=1)
    start = vertices[None, :, :]
    edge = (np.concatenate([vertices[1:], vertices[:1]]) - vertices)[None, :, :]
    rel = targets[:, None, :] - start
    u = np.clip(np.sum(rel * edge, axis=2) / np.sum(edge * edge, axis=2), 0.0, 1.0)
    foot = start + u[:, :, None] * edge
    dist = np.linalg.norm(targets[:, None, :] - foot, axis=2)
    k = np.argmin(dist, axis=1)
    rows = np.arange(len(targets))
    nearest = np.where(inside[:, None], targets, foot[rows, k])
    return nearest, np.where(inside, 0.0, dist[rows, k])


def shrunk_patch(patch: Patch, margin: float | np.ndarray) -> np.ndarray:
    """The patch's vertices after moving every edge inward by margin [m] (maybe empty).

    ``margin`` is one value for every edge or one per edge (V,), as the rows of ``patch.A``.
    """
    big = np.max(np.abs(patch.vertices)) + 10.0
    box = np.array([[-big, -big], [big, -big], [big, big], [-big, big]])
    return clip(box, patch.A, patch.b - margin)


def terrain_heights(blocks: Sequence[Block], points: np.ndarray) -> np.ndarray:
    """Top height of the highest block under each point (N, 2) [m]; −inf off the terrain."""
    out = np.full(len(points), -np.inf)
    for blk in blocks:
        c, s = math.cos(blk.yaw), math.sin(blk.yaw)
        d = points - [blk.x, blk.y]
        u, v = d @ [c, s], d @ [-s, c]
        on = (np.abs(u) <= 0.5 * blk.lx) & (np.abs(v) <= 0.5 * blk.ly)
        out[on] = np.maximum(out[on], float(blk.z))
    return out


def riser_edges(patch: Patch, world: World, probe: float = 0.005, samples: int = 5) -> np.ndarray:
    """Which edges of a patch border terrain higher than the patch (V,) booleans.

    A patch's straight edges lie the foot radius inside its visible region; an
    edge borders a riser up when a point ``probe`` [m] beyond the visible
    region's boundary, at any of ``samples`` points along the edge, is on a
    higher block (edges inside a height level or at a drop do not).
    """
    verts = patch.vertices
    ends = np.roll(verts, -1, axis=0)
    u = (np.arange(samples) + 0.5) / samples
    along = verts[:, None, :] + u[None, :, None] * (ends - verts)[:, None, :]
    out = along + (world.foot_radius + probe) * patch.A[:, None, :]
    z = terrain_heights(world.blocks, out.reshape(-1, 2)).reshape(len(verts), samples)
    return np.any(z > patch.z + Z_TOL, axis=1)


def riser_offsets(
    normals: np.ndarray, theta: float, half_size: tuple[float, float], reach: float
) -> np.ndarray:
    """How much farther in than the foot radius each riser edge must move at yaw θ [m].

    A sole rectangle of half sizes ``half_size`` (length, width) [m] at yaw θ
    reaches ``a |n·u| + b |n·v|`` toward an edge of outward normal n (u, v its
    axes); it must keep ``reach`` [m] of a patch's edge, which lies the foot
    radius in from the riser: (R,) offsets ``max(0, extent − reach)`` for
    normals (R, 2), ``reach`` being the foot radius less the clearance.
    """
    c, s = math.cos(theta), math.sin(theta)
    a, b = half_size
    extent = a * np.abs(normals @ [c, s]) + b * np.abs(normals @ [-s, c])
    return np.maximum(extent - reach, 0.0)


def kinematic_halfplanes(
    stance: Footstep, robot: RobotParams, tol: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Half-planes (A, b) of region (12) for the footstep after ``stance``, tightened by tol [m].

    The next footstep is of the other side; the region is the robot's, placed at
    the stance footstep and turned by its yaw.
    """
    verts = robot.region_for(stance.other_side()) @ rotation(stance.theta).T
    A, b = halfplanes(verts + np.array([stance.x, stance.y]))
    return A, b - tol


def reach(robot: RobotParams) -> float:
    """Longest planar step the kinematic region allows [m] (its farthest vertex)."""
    return float(max(math.hypot(*v) for v in robot.kinematic_region))
