"""The patches' nearest-point queries: the polygon's nearest point and distance."""

from __future__ import annotations

import numpy as np
from shapely.geometry import Point, Polygon
from shapely.ops import nearest_points

from fapa.adaptation.geometry import ConvexPolygon, Geometry

from .stones import stones


def test_the_nearest_point_of_a_patch_is_shapelys(template):
    world, _ = stones(template)
    rng = np.random.default_rng(0)
    inside = 0
    for patch in world.patches:
        poly, shape = ConvexPolygon.of(patch), Polygon(patch.vertices)
        lo, hi = patch.vertices.min(axis=0) - 0.3, patch.vertices.max(axis=0) + 0.3
        for p in rng.uniform(lo, hi, size=(40, 2)):
            q, d = poly.nearest(p)
            assert abs(d - shape.distance(Point(p))) < 1e-12
            if d == 0.0:
                assert q is p
                inside += 1
            else:
                ref = nearest_points(shape.exterior, Point(p))[0]
                assert np.hypot(q[0] - ref.x, q[1] - ref.y) < 1e-9
    assert inside > 50


def test_the_distances_to_many_patches_are_the_nearest_points(template):
    world, _ = stones(template)
    geometry = Geometry(template, world)
    rng = np.random.default_rng(1)
    ks = np.arange(len(world.patches), dtype=np.int64)
    zero = 0
    for p in rng.uniform(geometry.xy_lo + 0.8, geometry.xy_hi - 0.8, size=(300, 2)):
        d = geometry.distances(p, ks)
        assert np.array_equal(d, [poly.nearest(p)[1] for poly in geometry.polygons])
        zero += int(np.count_nonzero(d == 0.0))
        some = rng.choice(ks, size=5)  # any subset, in any order, repeats
        assert np.array_equal(geometry.distances(p, some), d[some])
    assert zero > 30  # points inside patches as well as outside
