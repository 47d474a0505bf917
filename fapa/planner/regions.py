"""Convex polygons for footstep placement: half-plane clipping and nearest points.

A footstep's centre is admissible where its reduced patch (shrunk by a margin)
meets the kinematic region (12) of the previous footstep; both are convex, so
their intersection is a convex polygon computed by clipping one with the
half-planes of the other (Sutherland–Hodgman). Polygons are (V, 2) arrays of
counter-clockwise vertices [m].
"""

from __future__ import annotations

import math

import numpy as np

from fapa.plan import Footstep, rotation
from fapa.robot import RobotParams
from fapa.world import Patch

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


def shrunk_patch(patch: Patch, margin: float) -> np.ndarray:
    """The patch's vertices after moving every edge inward by margin [m] (maybe empty)."""
    big = np.max(np.abs(patch.vertices)) + 10.0
    box = np.array([[-big, -big], [big, -big], [big, big], [-big, big]])
    return clip(box, patch.A, patch.b - margin)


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
