import numpy as np
import pytest

from fapa.errors import InputError
from fapa.run import RunConfig, run
from fapa.sim.push import parse_push

PAPER_PUSH = "4.5:15.6:-2,-1,0"


@pytest.mark.parametrize("scene", ["empty", "two-patches", "stairs"])
def test_every_paper_scene_walks_to_the_end_without_adaptation(scene):
    res = run(RunConfig(scene=scene), keep_ticks=True)
    s = res.summary
    assert s["outcome"] == "completed", s["reason"]
    assert s["steps_taken"] == s["steps_planned"]
    assert s["mpc"]["infeasible"] == 0
    # The ZMP stays in the moving box (box axes are the support foot's).
    for tick in res.ticks:
        c, sn = np.cos(tick.box_yaw), np.sin(tick.box_yaw)
        d = tick.zmp - tick.box_centre
        local = np.array([c * d[0] + sn * d[1], -sn * d[0] + c * d[1], d[2]])
        assert np.all(np.abs(local) <= 0.5 * tick.box_size + 1e-6)
    # The CoM ends at rest between the last two feet.
    last = res.ticks[-1]
    mid = 0.5 * (res.plan.steps[-1].position + res.plan.steps[-2].position)
    np.testing.assert_allclose(last.com[:2], mid[:2], atol=0.01)
    assert np.linalg.norm(last.com_velocity) < 0.05


def test_the_feet_land_where_planned_on_the_template(scenes):
    res = run(RunConfig(scene="stairs"), keep_ticks=True)
    plan = res.plan
    starts = plan.start_times
    for j in range(2, len(plan.steps)):
        # At the start of footstep j's double support its sole is on the footstep.
        k = min(round(starts[j] / 0.01), len(res.ticks) - 1)
        sole = next(s for s in res.ticks[k].soles if s.side == plan.steps[j].side)
        np.testing.assert_allclose(sole.position, plan.steps[j].position, atol=1e-6)


def test_the_papers_push_makes_plain_is_mpc_infeasible_on_empty():
    s = run(RunConfig(scene="empty", pushes=(parse_push(PAPER_PUSH),))).summary
    assert s["outcome"] == "infeasible"
    assert 4.5 <= s["t_end"] <= 4.6
    assert s["mpc"]["infeasible"] == 1
    assert "infeasible" in s["reason"]


def test_a_small_push_is_recovered_and_reported_as_applied():
    s = run(RunConfig(scene="empty", pushes=(parse_push("4.5:2:-2,-1,0"),))).summary
    assert s["outcome"] == "completed"
    (p,) = s["pushes"]
    assert p["applied"]
    assert p["dv_expected_mps"] == pytest.approx(0.02)
    assert p["dv_estimated_along_mps"] == pytest.approx(0.02, rel=0.02)


def test_duration_stops_the_run_early():
    s = run(RunConfig(scene="empty", duration=2.0)).summary
    assert s["outcome"] == "completed" and s["t_end"] == pytest.approx(2.0)
    assert s["steps_taken"] < s["steps_planned"]


@pytest.mark.parametrize(
    ("config", "message"),
    [
        (RunConfig(plant="atlas"), "unknown plant 'atlas'; available: template"),
        (RunConfig(robot="atlas"), "unknown robot 'atlas'; available:"),
        (RunConfig(adapt="magic"), "unknown adaptation 'magic'"),
        (RunConfig(duration=-1.0), "duration"),
        (RunConfig(mpc_solver="osqp"), "unknown IS-MPC solver 'osqp'"),
    ],
)
def test_bad_configurations_are_refused_before_running(config, message):
    with pytest.raises(InputError, match=message):
        run(config)


@pytest.mark.parametrize(
    ("scene", "adapt", "magnitude"),
    [("empty", "f-fapa", 15.6), ("two-patches", "f-fapa", 7.8), ("two-patches", "v-fapa", 15.6)],
)
def test_the_papers_pushes_are_survived_with_fapa_with_no_infeasible_tick(scene, adapt, magnitude):
    res = run(
        RunConfig(scene=scene, adapt=adapt, pushes=(parse_push(f"4.5:{magnitude}:-2,-1,0"),)),
        keep_ticks=True,
    )
    s = res.summary
    assert s["outcome"] == "completed", s["reason"]
    assert s["mpc"]["infeasible"] == 0
    assert s["fapa"]["adaptations"] >= 1
    assert s["steps_taken"] == s["steps_planned"]
    if adapt == "v-fapa":
        # Footstep 5, the first one up (z = 0.06), was moved to the ground patch.
        assert res.plan.steps[5].z == pytest.approx(0.0)
        assert res.candidate.steps[5].z == pytest.approx(0.06)
    else:
        assert [f.z for f in res.plan.steps] == [f.z for f in res.candidate.steps]


def test_the_stairs_with_several_pushes_complete_with_v_fapa():
    pushes = tuple(parse_push(p) for p in ("4.5:8:-2,-1,0", "8.5:8:0,1,0", "12:6:1,-1,0"))
    s = run(RunConfig(scene="stairs", adapt="v-fapa", pushes=pushes)).summary
    assert s["outcome"] == "completed", s["reason"]
    assert s["mpc"]["infeasible"] == 0
    assert all(p["applied"] for p in s["pushes"])


def test_without_fapa_the_same_two_patches_push_is_not_survived():
    s = run(RunConfig(scene="two-patches", pushes=(parse_push("4.5:7.8:-2,-1,0"),))).summary
    assert s["outcome"] == "infeasible"


def test_a_generated_world_is_built_once_per_process_and_its_runs_are_unchanged():
    from fapa import run as run_module

    name = "world:stairs-up:7"
    run_module._GENERATED.pop((name, "talos"), None)
    config = RunConfig(scene=name, plant="template", robot="talos", duration=3.0)
    first = run(config).summary
    _, _, _, plan = run_module.prepare(config)
    assert run_module.prepare(config)[3] is plan  # kept, not planned again
    second = run(config).summary
    for key in ("outcome", "t_end", "steps_taken", "fapa", "mpc"):
        a, b = first[key], second[key]
        if isinstance(a, dict):
            a = {k: v for k, v in a.items() if "ms" not in k}
            b = {k: v for k, v in b.items() if "ms" not in k}
        assert a == b
    # a scene file is built afresh at every run (it may have changed on disk)
    stairs = RunConfig(scene="stairs", plant="template", duration=0.1)
    assert run_module.prepare(stairs)[3] is not run_module.prepare(stairs)[3]


def test_a_plan_cannot_be_changed_in_place():
    from fapa.run import prepare

    _, _, _, plan = prepare(RunConfig(scene="stairs", plant="template"))
    with pytest.raises(ValueError, match="read-only"):
        plan._anchors[0, 0] = 1.0  # the moving box's anchors, shared by every run of the plan
