"""Tests of fapa.world: blocks, patches, adjacency and validation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from fapa.errors import InputError, SceneError
from fapa.world import ARC_SEGMENTS, Block, Patch, World, build_world

R = 0.1


def polygon(patch: Patch) -> Polygon:
    return Polygon(patch.vertices)


def reduced_visible(low: Block, higher: list[Block], r: float) -> shapely.Geometry:
    """Reference reduction of a block's visible part, computed directly with shapely."""
    visible = Polygon(low.corners())
    for blk in higher:
        visible = visible.difference(Polygon(blk.corners()))
    return visible.buffer(-r, quad_segs=ARC_SEGMENTS, join_style="round")


def assert_patch_is_consistent(patch: Patch) -> None:
    v = patch.vertices
    assert v.ndim == 2 and v.shape[1] == 2 and len(v) >= 3
    assert patch.A.shape == v.shape and patch.b.shape == (len(v),)
    assert not np.allclose(v[0], v[-1]), "closing vertex repeated"
    np.testing.assert_allclose(np.linalg.norm(patch.A, axis=1), 1.0)
    np.testing.assert_allclose(np.sum(patch.A * v, axis=1), patch.b, atol=1e-12)
    # each edge's end vertex lies on that edge's line, every vertex satisfies every row
    np.testing.assert_allclose(np.sum(patch.A * np.roll(v, -1, axis=0), axis=1), patch.b, atol=1e-9)
    assert np.all(patch.A @ v.T <= patch.b[:, None] + 1e-9), "not convex"
    assert patch.area > 0.0, "not counter-clockwise"
    assert patch.contains(patch.centroid)


def assert_partition(world: World, expected: shapely.Geometry, z: float) -> None:
    """The patches at height z are convex, disjoint and cover exactly the expected region."""
    level = [p for p in world.patches if abs(p.z - z) < 1e-9]
    for patch in level:
        assert_patch_is_consistent(patch)
    for p, q in itertools.combinations(world.patches, 2):
        assert polygon(p).intersection(polygon(q)).area < 1e-9
    union = shapely.union_all([polygon(p) for p in level])
    assert sum(p.area for p in level) == pytest.approx(expected.area, abs=1e-6)
    assert union.symmetric_difference(expected).area < 1e-6


def test_single_block_gives_the_square_shrunk_by_the_foot_radius() -> None:
    world = build_world([Block(x=0.0, y=0.0, lx=1.0, ly=1.0, z=0.0)], foot_radius=R)
    assert len(world.patches) == 1
    patch = world.patches[0]
    assert_patch_is_consistent(patch)
    assert patch.index == 0 and patch.block == 0 and patch.z == 0.0
    assert world.foot_radius == R
    assert patch.area == pytest.approx(0.64)
    expected = {(0.4, 0.4), (-0.4, 0.4), (-0.4, -0.4), (0.4, -0.4)}
    assert {tuple(np.round(v, 12)) for v in patch.vertices} == expected
    np.testing.assert_allclose(patch.centroid, [0.0, 0.0], atol=1e-12)
    assert patch.contains([0.0, 0.0]) and patch.margin([0.0, 0.0]) == pytest.approx(0.4)
    assert patch.contains([0.39, -0.39]) and patch.margin([0.39, 0.0]) == pytest.approx(0.01)
    assert not patch.contains([0.45, 0.0]) and patch.margin([0.45, 0.0]) == pytest.approx(-0.05)
    assert not patch.contains([0.0, -0.41])
    assert world.adjacent(0) == ()


def test_patch_arrays_are_read_only() -> None:
    patch = build_world([Block(0.0, 0.0, 1.0, 1.0, 0.0)], foot_radius=R).patches[0]
    with pytest.raises(ValueError):
        patch.vertices[0, 0] = 5.0


def test_rotated_block_patch_contains_its_centre_and_keeps_its_area() -> None:
    block = Block(x=1.5, y=-0.7, lx=1.2, ly=0.6, z=0.2, yaw=0.6)
    world = build_world([block], foot_radius=R)
    assert len(world.patches) == 1
    patch = world.patches[0]
    assert_patch_is_consistent(patch)
    assert patch.area == pytest.approx((1.2 - 2 * R) * (0.6 - 2 * R))
    np.testing.assert_allclose(patch.centroid, [1.5, -0.7], atol=1e-9)
    assert patch.margin([1.5, -0.7]) == pytest.approx(0.3 - R)
    # the long axis is rotated: a point 0.45 m along it is inside, along world x it is not
    along = np.array([1.5, -0.7]) + 0.45 * np.array([math.cos(0.6), math.sin(0.6)])
    assert patch.contains(along)
    assert not patch.contains([1.5 + 0.45, -0.7])
    np.testing.assert_allclose(block.corners().mean(axis=0), [1.5, -0.7])
    assert Polygon(block.corners()).exterior.is_ccw


@pytest.mark.parametrize(
    "high",
    [
        Block(x=0.0, y=0.0, lx=0.5, ly=1.4, z=0.3),  # spans the middle: two pieces
        Block(x=0.9, y=0.0, lx=0.6, ly=1.4, z=0.3),  # covers one end
        Block(x=0.0, y=0.0, lx=0.5, ly=0.4, z=0.3),  # island in the middle: a hole
        Block(x=0.2, y=0.1, lx=0.5, ly=0.4, z=0.3, yaw=0.5),  # rotated island
    ],
    ids=["middle", "end", "island", "rotated-island"],
)
def test_partly_covered_block_splits_into_disjoint_convex_patches(high: Block) -> None:
    low = Block(x=0.0, y=0.0, lx=2.0, ly=1.0, z=0.0)
    world = build_world([low, high], foot_radius=R)
    expected = reduced_visible(low, [high], R)
    assert_partition(world, expected, z=0.0)
    high_region = Polygon(high.corners()).buffer(-R)
    arc_error = R * (1.0 - math.cos(math.pi / (4 * ARC_SEGMENTS)))
    for patch in world.patches:
        if patch.z == 0.0:
            assert patch.block == 0
            assert polygon(patch).intersection(high_region).area == 0.0
            assert polygon(patch).distance(Polygon(high.corners())) >= R - arc_error - 1e-9
    top = [p for p in world.patches if p.z == 0.3]
    assert len(top) == 1 and top[0].block == 1
    assert top[0].area == pytest.approx(high_region.area)


def test_l_shaped_visible_region_is_cut_into_several_convex_patches() -> None:
    low = Block(x=0.0, y=0.0, lx=2.0, ly=2.0, z=0.0)
    high = Block(x=0.5, y=0.5, lx=1.0, ly=1.0, z=0.5)
    world = build_world([low, high], foot_radius=R)
    expected = reduced_visible(low, [high], R)
    assert not expected.equals(expected.convex_hull)
    level = [p for p in world.patches if p.z == 0.0]
    assert len(level) >= 2
    assert_partition(world, expected, z=0.0)
    # the two arms of the L are reachable from each other
    arm_x = world.patch_at([0.5, -0.5])
    arm_y = world.patch_at([-0.5, 0.5])
    assert arm_x is not None and arm_y is not None and arm_x.z == 0.0
    corner = world.patch_at([-0.5, -0.5])
    assert corner is not None
    assert corner.index == arm_x.index or corner.index in world.adjacent(arm_x.index)


def test_overlapping_blocks_of_the_same_height_give_disjoint_patches() -> None:
    a = Block(x=0.0, y=0.0, lx=2.0, ly=0.6, z=0.1)
    b = Block(x=0.0, y=0.0, lx=0.6, ly=2.0, z=0.1)
    world = build_world([a, b], foot_radius=R)
    expected = shapely.union_all([Polygon(a.corners()), Polygon(b.corners())]).buffer(
        -R, quad_segs=ARC_SEGMENTS, join_style="round"
    )
    assert_partition(world, expected, z=0.1)
    assert {p.block for p in world.patches} == {0, 1}


STAIR_DEPTH = 0.3
STAIRS = 7


def staircase(rise: float) -> list[Block]:
    """Stair k is visible on x in [0.3 k, 0.3 (k + 1)] and extends 0.3 m under stair k + 1."""
    return [
        Block(x=STAIR_DEPTH * (k + 1), y=0.0, lx=2 * STAIR_DEPTH, ly=1.0, z=rise * (k + 1))
        for k in range(STAIRS)
    ]


def stair_centre(k: int) -> np.ndarray:
    return np.array([STAIR_DEPTH * (k + 0.5), 0.0])


def test_staircase_gives_one_patch_per_stair_ordered_by_height() -> None:
    rise = 0.05
    world = build_world(staircase(rise), foot_radius=R)
    assert len(world.patches) == STAIRS
    heights = [p.z for p in world.patches]
    assert heights == sorted(heights)
    np.testing.assert_allclose(heights, rise * np.arange(1, STAIRS + 1))
    for k, patch in enumerate(world.patches):
        assert_patch_is_consistent(patch)
        assert patch.block == k and len(patch.vertices) == 4
        depth = STAIR_DEPTH if k < STAIRS - 1 else 2 * STAIR_DEPTH
        assert patch.area == pytest.approx((depth - 2 * R) * (1.0 - 2 * R))
        found = world.patch_at(stair_centre(k))
        assert found is patch
        assert world.patch_at(stair_centre(k), z=patch.z) is patch
        assert world.patch_at(stair_centre(k), z=patch.z + rise) is None
        assert world.height_at(stair_centre(k)) == pytest.approx(rise * (k + 1))


def test_staircase_links_consecutive_stairs_but_not_stairs_two_apart() -> None:
    world = build_world(staircase(rise=0.06), foot_radius=R)
    assert len(world.patches) == STAIRS
    for i in range(STAIRS):
        expected = tuple(j for j in (i - 1, i + 1) if 0 <= j < STAIRS)
        assert world.adjacent(i) == expected
        assert i not in world.adjacent(i)
    for i, j in itertools.permutations(range(STAIRS), 2):
        assert (j in world.adjacent(i)) == (i in world.adjacent(j))


@pytest.mark.parametrize(("gap", "linked"), [(0.2, True), (0.3, False)])
def test_a_gap_wider_than_reach_breaks_adjacency(gap: float, linked: bool) -> None:
    # patches are 2 r further apart than the blocks: distance = gap + 0.2 vs reach 0.45
    blocks = [Block(0.0, 0.0, 1.0, 1.0, 0.0), Block(1.0 + gap, 0.0, 1.0, 1.0, 0.05)]
    world = build_world(blocks, foot_radius=R, reach=0.45)
    assert len(world.patches) == 2
    assert polygon(world.patches[0]).distance(polygon(world.patches[1])) == pytest.approx(
        gap + 2 * R
    )
    assert (1 in world.adjacent(0)) is linked
    assert (0 in world.adjacent(1)) is linked


def test_adjacency_respects_asymmetric_height_bounds() -> None:
    blocks = [Block(0.0, 0.0, 1.0, 1.0, 0.0), Block(1.1, 0.0, 1.0, 1.0, 0.15)]
    world = build_world(blocks, foot_radius=R, dz_min=-0.2, dz_max=0.1)
    assert world.adjacent(0) == ()  # stepping up 0.15 m exceeds dz_max
    assert world.adjacent(1) == (0,)  # stepping down 0.15 m is within dz_min


def test_nearest_patch_picks_the_largest_margin_even_outside_every_patch() -> None:
    blocks = [Block(0.0, 0.0, 1.0, 1.0, 0.0), Block(2.0, 0.0, 1.0, 1.0, 0.0)]
    world = build_world(blocks, foot_radius=R)
    point = [1.3, 0.0]
    assert world.patch_at(point) is None
    nearest = world.nearest_patch(point)
    assert nearest.block == 1
    assert nearest.margin(point) == pytest.approx(-0.3)  # patch 1 starts at x = 1.6
    assert world.nearest_patch(point, z=0.0) is nearest
    with pytest.raises(InputError, match="no patch at height"):
        world.nearest_patch(point, z=0.5)


def test_malformed_blocks_raise_scene_error_naming_the_field() -> None:
    good = Block(0.0, 0.0, 1.0, 1.0, 0.0)
    with pytest.raises(SceneError, match=r"block 1.*\blx\b"):
        build_world([good, Block(0.0, 0.0, 0.0, 1.0, 0.0)], foot_radius=R)
    with pytest.raises(SceneError, match=r"block 0.*\bly\b"):
        build_world([Block(0.0, 0.0, 1.0, -1.0, 0.0)], foot_radius=R)
    with pytest.raises(SceneError, match=r"block 0.*\bz\b"):
        build_world([Block(0.0, 0.0, 1.0, 1.0, math.nan)], foot_radius=R)
    with pytest.raises(SceneError, match=r"block 1.*\byaw\b"):
        build_world([good, Block(0.0, 0.0, 1.0, 1.0, 0.0, yaw=math.inf)], foot_radius=R)
    with pytest.raises(SceneError, match="empty"):
        build_world([], foot_radius=R)
    with pytest.raises(SceneError, match="foot_radius"):
        build_world([good], foot_radius=-0.1)


def test_blocks_narrower_than_the_foot_vanish_and_none_left_is_an_error() -> None:
    narrow = Block(3.0, 0.0, 0.15, 1.0, 0.0)
    world = build_world([Block(0.0, 0.0, 1.0, 1.0, 0.0), narrow], foot_radius=R)
    assert [p.block for p in world.patches] == [0]
    with pytest.raises(SceneError, match="no patch is left after reduction"):
        build_world([narrow], foot_radius=R)


def test_height_at_returns_the_highest_block_top_and_none_off_the_terrain() -> None:
    blocks = [
        Block(0.0, 0.0, 2.0, 2.0, 0.0),
        Block(0.5, 0.0, 1.0, 1.0, 0.2),
        Block(3.0, 0.0, 1.0, 1.0, -0.1, yaw=math.pi / 4),
    ]
    world = build_world(blocks, foot_radius=R)
    assert world.height_at([0.5, 0.0]) == pytest.approx(0.2)
    assert world.height_at([-0.5, 0.5]) == pytest.approx(0.0)
    assert world.height_at([0.95, 0.0]) == pytest.approx(0.2)  # unreduced: near the edge
    assert world.height_at([3.0, 0.65]) == pytest.approx(-0.1)  # inside the rotated diamond
    assert world.height_at([3.45, 0.45]) is None  # inside its bounding box only
    assert world.height_at([10.0, 0.0]) is None
