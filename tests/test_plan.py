from itertools import pairwise

import numpy as np
import pytest

from fapa.errors import PlanError
from fapa.plan import Footstep, Plan, kinematic_margin, validate_plan, walk_plan
from fapa.world import Block, build_world


@pytest.fixture(scope="module")
def flat(template):
    return build_world([Block(1.5, 0.0, 6.0, 3.0, 0.0)], template.foot_radius)


def test_a_walk_alternates_feet_and_ends_with_the_feet_side_by_side(flat):
    plan = walk_plan([[0, 0], [1.0, 0]], 0.25, 0.2, 0.4, 0.6, heights=flat)
    sides = [f.side for f in plan.steps]
    assert all(a != b for a, b in pairwise(sides))
    assert plan.steps[-1].x == pytest.approx(plan.steps[-2].x)
    assert abs(plan.steps[-1].y - plan.steps[-2].y) == pytest.approx(0.2)
    assert len(plan) == 2 + 4 + 1


def test_start_times_phases_and_duration_follow_the_conventions(flat):
    plan = walk_plan([[0, 0], [1.0, 0]], 0.25, 0.2, 0.4, 0.6, heights=flat, t_init=1.0)
    st = plan.start_times
    assert st[1] == 1.0 and st[2] == pytest.approx(2.0) and st[3] == pytest.approx(3.0)
    ph = plan.phase_at(2.2)
    assert ph.step == 2 and ph.in_double_support and ph.t_in_phase == pytest.approx(0.2)
    ph = plan.phase_at(2.5)
    assert ph.step == 2 and not ph.in_double_support and ph.t_in_phase == pytest.approx(0.1)
    assert plan.phase_at(0.3).step == 1
    assert plan.duration == pytest.approx(1.0 + 5 * 1.0 + 0.4 + 1.0)
    assert plan.phase_at(plan.duration).finished


def test_the_moving_box_moves_between_anchors_during_double_support_only(flat):
    plan = walk_plan([[0, 0], [1.0, 0]], 0.25, 0.2, 0.4, 0.6, heights=flat)
    st = plan.start_times
    c = plan.box_centres(np.array([0.0, st[1] + 0.2, st[1] + 0.4, st[1] + 0.8, st[2] + 0.2]))
    np.testing.assert_allclose(c[0], plan.anchor(0), atol=1e-12)  # standing: between the feet
    np.testing.assert_allclose(c[1], 0.5 * (plan.anchor(0) + plan.anchor(1)), atol=1e-12)
    np.testing.assert_allclose(c[2], plan.steps[1].position, atol=1e-12)
    np.testing.assert_allclose(c[3], plan.steps[1].position, atol=1e-12)  # single support: held
    np.testing.assert_allclose(
        c[4], 0.5 * (plan.steps[1].position + plan.steps[2].position), atol=1e-12
    )
    np.testing.assert_allclose(plan.box_centres(np.array([1e3]))[0], plan.anchor(len(plan) - 1))


def test_override_replaces_only_the_subplan_and_keeps_the_rest(flat):
    plan = walk_plan([[0, 0], [1.5, 0]], 0.25, 0.2, 0.4, 0.6, heights=flat)
    sub = plan.subplan(3, 3)
    assert len(sub) == 4
    moved = tuple(Footstep(f.x - 0.05, f.y, f.z, f.theta, f.t_ds, 0.55, f.side) for f in sub)
    new = plan.override(3, moved)
    assert new.steps[:3] == plan.steps[:3]
    assert new.steps[3:7] == moved
    assert new.steps[7:] == plan.steps[7:]
    assert new.start_times[4] == pytest.approx(plan.start_times[4] - 0.05)
    with pytest.raises(PlanError, match="side"):
        plan.override(3, moved[1:2])


def test_the_kinematic_margin_is_positive_inside_the_region_and_rotates_with_the_foot(template):
    right = Footstep(0.0, 0.0, 0.0, 0.0, 0.4, 0.6, "right")
    assert kinematic_margin(right, Footstep(0.0, 0.2, 0, 0, 0.4, 0.6, "left"), template) > 0
    assert kinematic_margin(right, Footstep(0.0, 0.05, 0, 0, 0.4, 0.6, "left"), template) < 0
    assert kinematic_margin(right, Footstep(0.4, 0.2, 0, 0, 0.4, 0.6, "left"), template) < 0
    turned = Footstep(0.0, 0.0, 0.0, np.pi / 2, 0.4, 0.6, "right")
    # Rotated by 90°: "left of the foot" is now −x.
    assert kinematic_margin(turned, Footstep(-0.2, 0.0, 0, 0, 0.4, 0.6, "left"), template) > 0
    left = Footstep(0.0, 0.0, 0.0, 0.0, 0.4, 0.6, "left")
    assert kinematic_margin(left, Footstep(0.0, -0.2, 0, 0, 0.4, 0.6, "right"), template) > 0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"x": 0.9}, "footstep 4: outside the kinematic region"),
        ({"t_ss": 0.9}, "footstep 4: single support 0.900 s outside"),
        ({"t_ds": 0.1}, "footstep 4: double support 0.100 s outside"),
        ({"z": 0.2}, "footstep 4 .* not on any patch"),
        ({"y": 5.0}, "footstep 4 .* not on any patch"),
        ({"theta": 0.6}, "footstep 4: yaw change"),
    ],
)
def test_an_invalid_plan_is_refused_naming_the_footstep_and_the_bound(
    flat, template, change, message
):
    plan = walk_plan([[0, 0], [1.5, 0]], 0.25, 0.2, 0.4, 0.6, heights=flat)
    validate_plan(plan, flat, template)
    with pytest.raises(PlanError, match=message):
        validate_plan(plan.with_step(4, **change), flat, template)


def test_a_plan_needs_three_footsteps():
    f = Footstep(0, 0, 0, 0, 0, 0, "left")
    with pytest.raises(PlanError, match="at least 3"):
        Plan((f, f))
