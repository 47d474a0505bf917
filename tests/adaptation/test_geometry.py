"""The patches' nearest-point queries: the polygon's nearest point and distance."""

from __future__ import annotations

import numpy as np
from shapely.geometry import Point, Polygon
from shapely.ops import nearest_points

from fapa.adaptation.geometry import ConvexPolygon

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
