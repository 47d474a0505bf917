"""The world of stairs: blocks of terrain and the convex patches built from them.

A scene's terrain is a list of :class:`Block` — boxes seen from above, each with
a flat top face at height ``z``. The robot walks on those top faces. Following
Sect. III.A of the paper, :func:`build_world` turns them into *patches*:

1. blocks with the same top height are merged (union);
2. the visible part of a height level is its union minus the union of every
   block with a strictly higher top;
3. the visible part is reduced inward by the foot's circumscribed radius ``r``
   (Minkowski difference with a disc), so that a footstep whose centre lies in
   the reduced region fits at any orientation;
4. the reduced region, possibly non-convex or disconnected, is cut into
   non-overlapping convex polygons (constrained Delaunay triangulation followed
   by a Hertel–Mehlhorn merge), each stored in H-representation ``A p <= b``.

The disc is approximated by a polygon with :data:`ARC_SEGMENTS` segments per
quarter circle, so near a reflex corner of a visible region a patch may reach
into the exact reduction by at most ``r * (1 - cos(pi / (4 * ARC_SEGMENTS)))``
(about 2 % of ``r``). Straight edges are reduced exactly by ``r``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
import shapely
from numpy.typing import ArrayLike
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from fapa.errors import InputError, SceneError

__all__ = ["ARC_SEGMENTS", "Z_TOL", "Block", "Patch", "World", "build_world"]

logger = logging.getLogger(__name__)

ARC_SEGMENTS = 4
"""Segments per quarter circle used to approximate the foot disc."""

Z_TOL = 1e-3
"""Height tolerance when a patch is looked up at a given height [m]."""

_LEVEL_TOL = 1e-9
"""Blocks whose tops differ by at most this are at the same height [m]."""

_MIN_AREA = 1e-6
"""Pieces smaller than this are dropped [m²]."""

_SIN_TOL = 1e-9
"""Sine of the turn angle below which three vertices count as collinear."""


@dataclass(frozen=True)
class Block:
    """A box of terrain seen from above; the robot walks on its top face.

    Attributes:
        x: centre along the world x axis [m].
        y: centre along the world y axis [m].
        lx: size along the block's own x axis [m], > 0.
        ly: size along the block's own y axis [m], > 0.
        z: height of the top face [m].
        yaw: rotation of the block's axes about the world z axis [rad].
    """

    x: float
    y: float
    lx: float
    ly: float
    z: float
    yaw: float = 0.0

    def corners(self) -> np.ndarray:
        """The four corners of the top face, counter-clockwise, shape (4, 2) [m]."""
        hx, hy = 0.5 * self.lx, 0.5 * self.ly
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.array([self.x, self.y])

    def covers(self, p_xy: ArrayLike, tol: float = 1e-12) -> bool:
        """Whether the point p_xy [m] lies on the top face (boundary included)."""
        d = np.asarray(p_xy, dtype=float) - np.array([self.x, self.y])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        u, v = c * d[0] + s * d[1], -s * d[0] + c * d[1]
        return abs(u) <= 0.5 * self.lx + tol and abs(v) <= 0.5 * self.ly + tol


@dataclass(frozen=True, eq=False)
class Patch:
    """A flat convex region available to the centre of a footstep.

    Row ``i`` of ``A`` and ``b`` belongs to the edge from ``vertices[i]`` to
    ``vertices[i + 1]`` (cyclically): ``A[i]`` is its outward unit normal and
    ``b[i] = A[i] @ vertices[i]``.

    Attributes:
        index: position in :attr:`World.patches`.
        vertices: corners, counter-clockwise, convex, no closing duplicate, (V, 2) [m].
        A: outward unit normals, one row per edge, (V, 2).
        b: offsets so that a point p is inside iff ``A @ p <= b``, (V,) [m].
        z: height [m].
        block: index of the block the patch comes from.
    """

    index: int
    vertices: np.ndarray
    A: np.ndarray
    b: np.ndarray
    z: float
    block: int

    def __post_init__(self) -> None:
        for name in ("vertices", "A", "b"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def margin(self, p_xy: ArrayLike) -> float:
        """Smallest slack ``min_i (b_i - A_i p)`` [m]: >= 0 inside, < 0 outside."""
        p = np.asarray(p_xy, dtype=float)
        return float(np.min(self.b - self.A @ p))

    def contains(self, p_xy: ArrayLike, tol: float = 1e-9) -> bool:
        """Whether p_xy [m] satisfies ``A p <= b + tol`` (tol [m])."""
        return self.margin(p_xy) >= -tol

    @property
    def area(self) -> float:
        """Area of the patch [m²]."""
        x, y = self.vertices[:, 0], self.vertices[:, 1]
        return float(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))

    @property
    def centroid(self) -> np.ndarray:
        """Area centroid of the patch, shape (2,) [m]."""
        x, y = self.vertices[:, 0], self.vertices[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = x * yn - xn * y
        a6 = 3.0 * np.sum(cross)
        return np.array([np.sum((x + xn) * cross) / a6, np.sum((y + yn) * cross) / a6])


@dataclass(frozen=True, eq=False)
class World:
    """The terrain and its patches, as built by :func:`build_world`.

    Attributes:
        blocks: the terrain blocks, in scene order.
        patches: the patches, sorted by height, then block index.
        foot_radius: radius of the disc the visible regions were reduced by [m].
        adjacency: for each patch, the indices of the patches a foot can step
            to from it (itself excluded).
    """

    blocks: tuple[Block, ...]
    patches: tuple[Patch, ...]
    foot_radius: float
    adjacency: tuple[tuple[int, ...], ...]

    def _candidates(self, z: float | None) -> list[Patch]:
        if z is None:
            return list(self.patches)
        return [p for p in self.patches if abs(p.z - z) <= Z_TOL]

    def patch_at(self, p_xy: ArrayLike, z: float | None = None, tol: float = 1e-9) -> Patch | None:
        """The patch containing p_xy [m], or None.

        Args:
            p_xy: point (x, y) [m].
            z: if given, only patches within :data:`Z_TOL` of this height [m] count.
            tol: how far outside a patch a point may be and still count [m].

        On a boundary shared by two patches, the one with the larger margin wins.
        """
        best: Patch | None = None
        best_margin = -math.inf
        for patch in self._candidates(z):
            m = patch.margin(p_xy)
            if m >= -tol and m > best_margin:
                best, best_margin = patch, m
        return best

    def nearest_patch(self, p_xy: ArrayLike, z: float | None = None) -> Patch:
        """The patch with the largest margin at p_xy [m] (the margin may be negative).

        Args:
            p_xy: point (x, y) [m].
            z: if given, only patches within :data:`Z_TOL` of this height [m] count.

        Raises:
            InputError: no patch lies at height z.
        """
        candidates = self._candidates(z)
        if not candidates:
            heights = sorted({round(p.z, 6) for p in self.patches})
            raise InputError(f"no patch at height z={z} m; patch heights are {heights}")
        return max(candidates, key=lambda patch: patch.margin(p_xy))

    def adjacent(self, index: int) -> tuple[int, ...]:
        """Indices of the patches a foot can step to from patch ``index`` (itself excluded)."""
        if not 0 <= index < len(self.patches):
            raise InputError(f"patch index {index} out of range 0..{len(self.patches) - 1}")
        return self.adjacency[index]

    def height_at(self, p_xy: ArrayLike) -> float | None:
        """Top height of the highest block under p_xy [m] (unreduced), None off the terrain."""
        heights = [float(blk.z) for blk in self.blocks if blk.covers(p_xy)]
        return max(heights) if heights else None


def build_world(
    blocks: Sequence[Block],
    foot_radius: float,
    dz_min: float = -0.10,
    dz_max: float = 0.10,
    reach: float = 0.45,
) -> World:
    """Build the patches of a world of stairs and their adjacency.

    Args:
        blocks: the terrain blocks.
        foot_radius: circumscribed radius of the footprint; visible regions are
            reduced by it [m], >= 0.
        dz_min: lowest height change of a step from one patch to another [m].
        dz_max: highest height change of a step from one patch to another [m].
        reach: largest gap between two patches a foot can cross [m], >= 0.

    Patch j is adjacent to patch i when ``dz_min <= z_j - z_i <= dz_max`` and
    the distance between the two polygons is at most ``reach``.

    Raises:
        SceneError: a malformed block or parameter, or no patch left after reduction.
    """
    blocks = tuple(blocks)
    _validate(blocks, foot_radius, dz_min, dz_max, reach)
    r = float(foot_radius)
    rects = [Polygon(blk.corners()) for blk in blocks]

    pieces: list[tuple[float, int, np.ndarray]] = []  # (z, block, vertices)
    for level in _height_levels(blocks):
        z = max(float(blocks[i].z) for i in level)
        higher = [rects[j] for j, blk in enumerate(blocks) if float(blk.z) > z + _LEVEL_TOL]
        visible: BaseGeometry = shapely.union_all([rects[i] for i in level])
        if higher:
            visible = visible.difference(shapely.union_all(higher))
        reduced = visible.buffer(-r, quad_segs=ARC_SEGMENTS, join_style="round")
        reduced = reduced.simplify(_LEVEL_TOL)
        for i in level:
            if reduced.intersection(rects[i]).area < _MIN_AREA:
                logger.debug("block %d: nothing left of its top after reduction by %g m", i, r)
        for part in shapely.get_parts(reduced):
            if not isinstance(part, Polygon) or part.area < _MIN_AREA:
                continue
            for verts in _convex_pieces(part):
                piece = Polygon(verts)
                if piece.area < _MIN_AREA:
                    continue
                owner = max(level, key=lambda i: (rects[i].intersection(piece).area, -i))
                pieces.append((z, owner, verts))

    if not pieces:
        raise SceneError(f"no patch is left after reduction by foot_radius r={r} m")

    pieces.sort(key=lambda t: (t[0], t[1], *Polygon(t[2]).centroid.coords[0]))
    patches = tuple(_make_patch(k, z, blk, verts) for k, (z, blk, verts) in enumerate(pieces))
    polys = [Polygon(p.vertices) for p in patches]
    adjacency = tuple(
        tuple(
            j
            for j, pj in enumerate(patches)
            if j != i and dz_min <= pj.z - pi.z <= dz_max and polys[i].distance(polys[j]) <= reach
        )
        for i, pi in enumerate(patches)
    )
    logger.debug("built %d patches from %d blocks", len(patches), len(blocks))
    return World(blocks=blocks, patches=patches, foot_radius=r, adjacency=adjacency)


def _validate(
    blocks: tuple[Block, ...], foot_radius: float, dz_min: float, dz_max: float, reach: float
) -> None:
    if not blocks:
        raise SceneError("the block list is empty; a world needs at least one block")
    for i, blk in enumerate(blocks):
        if not isinstance(blk, Block):
            raise SceneError(f"block {i} is a {type(blk).__name__}, not a Block")
        for f in fields(Block):
            value = getattr(blk, f.name)
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise SceneError(f"block {i}: {f.name} must be a number, got {value!r}") from None
            if not math.isfinite(v):
                raise SceneError(f"block {i}: {f.name} must be finite, got {v}")
            if f.name in ("lx", "ly") and v <= 0.0:
                raise SceneError(f"block {i}: {f.name} must be > 0 m, got {v}")
    if not (math.isfinite(foot_radius) and foot_radius >= 0.0):
        raise SceneError(f"foot_radius must be finite and >= 0 m, got {foot_radius}")
    if not (math.isfinite(reach) and reach >= 0.0):
        raise SceneError(f"reach must be finite and >= 0 m, got {reach}")
    if not (math.isfinite(dz_min) and math.isfinite(dz_max) and dz_min <= dz_max):
        raise SceneError(f"need finite dz_min <= dz_max, got dz_min={dz_min}, dz_max={dz_max}")


def _height_levels(blocks: tuple[Block, ...]) -> list[list[int]]:
    """Block indices grouped by top height (within _LEVEL_TOL), lowest level first."""
    order = sorted(range(len(blocks)), key=lambda i: float(blocks[i].z))
    levels: list[list[int]] = []
    for i in order:
        if levels and float(blocks[i].z) - float(blocks[levels[-1][-1]].z) <= _LEVEL_TOL:
            levels[-1].append(i)
        else:
            levels.append([i])
    return levels


Ring = list[tuple[float, float]]


def _ccw(ring: Ring) -> Ring:
    x, y = np.array(ring).T
    signed = np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return ring if signed > 0 else ring[::-1]


def _turns(ring: Ring) -> tuple[np.ndarray, np.ndarray]:
    """Sine and cosine of the turn angle at each vertex of a closed ring."""
    p = np.array(ring)
    e_in = p - np.roll(p, 1, axis=0)
    e_out = np.roll(p, -1, axis=0) - p
    norms = np.linalg.norm(e_in, axis=1) * np.linalg.norm(e_out, axis=1)
    norms = np.where(norms > 0.0, norms, 1.0)
    cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
    dot = np.sum(e_in * e_out, axis=1)
    return cross / norms, dot / norms


def _is_convex(ring: Ring) -> bool:
    sin, cos = _turns(ring)
    return bool(np.all((sin > _SIN_TOL) | ((sin >= -_SIN_TOL) & (cos > 0.0))))


def _convex_pieces(poly: Polygon) -> list[np.ndarray]:
    """Cut a polygon (holes allowed) into non-overlapping convex pieces, CCW vertices.

    Triangulates it, then removes every diagonal whose two sides merge into a
    convex polygon (Hertel–Mehlhorn), longest diagonal first.
    """
    rings: dict[int, Ring] = {}
    for k, tri in enumerate(shapely.get_parts(shapely.constrained_delaunay_triangles(poly))):
        if tri.area > 0.0:
            rings[k] = _ccw([(float(x), float(y)) for x, y in tri.exterior.coords[:-1]])
    owner: dict[tuple[tuple[float, float], tuple[float, float]], int] = {}
    for k, ring in rings.items():
        for u, v in zip(ring, ring[1:] + ring[:1], strict=True):
            owner[(u, v)] = k
    diagonals = sorted(
        (e for e in owner if (e[1], e[0]) in owner and e[0] < e[1]),
        key=lambda e: -math.dist(*e),
    )
    for u, v in diagonals:
        a, b = owner.get((u, v)), owner.get((v, u))
        if a is None or b is None or a == b:
            continue
        ra, rb = rings[a], rings[b]
        ia, ib = ra.index(v), rb.index(u)
        merged = ra[ia:] + ra[:ia] + (rb[ib:] + rb[:ib])[1:-1]  # v..u, then u..v inner
        if not _is_convex(merged):
            continue
        rings[a] = merged
        del rings[b]
        del owner[(u, v)], owner[(v, u)]
        for e, k in owner.items():
            if k == b:
                owner[e] = a
    return [_drop_collinear(ring) for ring in rings.values()]


def _drop_collinear(ring: Ring) -> np.ndarray:
    """Vertices of a convex ring without repeated or collinear ones, shape (V, 2)."""
    pts = np.array(ring)
    while len(pts) > 3:
        sin, _ = _turns([tuple(p) for p in pts])
        flat = np.flatnonzero(np.abs(sin) <= _SIN_TOL)
        if flat.size == 0:
            break
        pts = np.delete(pts, flat[0], axis=0)
    return pts


def _make_patch(index: int, z: float, block: int, vertices: np.ndarray) -> Patch:
    edges = np.roll(vertices, -1, axis=0) - vertices
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    b = np.sum(normals * vertices, axis=1)
    return Patch(index=index, vertices=vertices, A=normals, b=b, z=z, block=block)
