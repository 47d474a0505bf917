"""On-line replanning: a new candidate from the footsteps placed so far to the goal."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fapa.adaptation.loop import AdaptationLoop
from fapa.plan import validate_plan
from fapa.robot import load_robot
from fapa.run import RunConfig, run
from fapa.scene import load_scene
from fapa.worlds import generate, write_scene


@pytest.fixture(scope="module")
def stairs(tmp_path_factory):
    path = tmp_path_factory.mktemp("worlds") / "stairs-up.toml"
    write_scene(generate("stairs-up", 0), path)
    return path


def test_a_replan_keeps_the_placed_footsteps_and_reaches_the_goal(stairs):
    robot = load_robot("template")
    scene = load_scene(str(stairs))
    world, plan = scene.build(robot)
    replanner = scene.replanner(world, robot)
    assert replanner is not None
    t = plan.start_times[4] + 0.5 * plan.steps[4].t_ds  # in the double support of footstep 4
    out = replanner.replan(plan, t)
    assert out is not None
    new, first = out
    assert first == plan.phase_at(t).step + 2
    assert new.steps[:first] == plan.steps[:first]
    validate_plan(new, world, robot)
    end = 0.5 * (new.steps[-1].position[:2] + new.steps[-2].position[:2])
    assert np.hypot(*(end - [replanner.goal.x, replanner.goal.y])) <= 0.1 + 1e-9
    # within its cooldown it does not replan again
    assert replanner.replan(new, t + 0.1) is None


def test_a_walk_scene_has_no_replanner():
    robot = load_robot("template")
    scene = load_scene("stairs")
    world, _ = scene.build(robot)
    assert scene.replanner(world, robot) is None


def _fail_fapa_once_at_3s(monkeypatch):
    """FAPA runs at tick 300 (t = 3 s) and its first result from then on is a failure."""
    original, due = AdaptationLoop.step, AdaptationLoop.due
    failed: list[float] = []

    def failing_once(self, at):
        new, res = original(self, at)
        if 3.0 <= at.t and not failed:
            failed.append(at.t)
            return at.plan, dataclasses.replace(res, found=False, status="forced failure")
        return new, res

    monkeypatch.setattr(AdaptationLoop, "step", failing_once)
    monkeypatch.setattr(AdaptationLoop, "due", lambda self, k, m: k == 300 or due(self, k, m))


def test_replanning_triggers_on_a_fapa_failure_and_the_run_goes_on(stairs, monkeypatch):
    """FAPA is made to fail once at 3 s: the loop replans and walks the new plan to the goal."""
    _fail_fapa_once_at_3s(monkeypatch)
    config = RunConfig(scene=str(stairs), plant="template", adapt="f-fapa")
    res = run(config, keep_ticks=True)
    s = res.summary
    assert s["outcome"] == "completed", s["reason"]
    assert s["planner"]["replans"] == 1
    t_replan, first, new = res.overrides[-1]
    assert t_replan >= 3.0
    assert res.candidate is new and res.plan.steps[:first] == new.steps[:first]
    # without replanning the same failure changes nothing: no replanner at all
    s0 = run(dataclasses.replace(config, replan=False)).summary
    assert s0["planner"] is None and s0["outcome"] == "completed"


def test_a_replanning_budget_that_is_not_positive_is_refused_before_the_run():
    from fapa.errors import InputError

    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match="replanning time limit must be positive"):
            run(RunConfig(replan_budget_ms=bad))


def test_a_replanned_candidate_less_feasible_than_the_plan_in_use_is_not_taken(stairs, monkeypatch):
    """The same forced failure, the planner's answer spoiled (its new footsteps 0.3 m to the
    side): the loop keeps the plan it has, counts the rejection, and walks on."""
    from fapa.planner.replan import Replanner

    replan = Replanner.replan

    def sideways(self, plan, t):
        out = replan(self, plan, t)
        if out is None:
            return None
        new, first = out
        moved = [dataclasses.replace(f, y=f.y + 0.3) for f in new.steps[first:]]
        return type(new)((*new.steps[:first], *moved), new.t_init), first

    _fail_fapa_once_at_3s(monkeypatch)
    monkeypatch.setattr(Replanner, "replan", sideways)
    res = run(RunConfig(scene=str(stairs), plant="template", adapt="f-fapa"), keep_ticks=True)
    s = res.summary
    assert s["planner"]["rejected"] == 1 and s["planner"]["replans"] == 0
    assert s["outcome"] == "completed", s["reason"]
    # the candidate is the scene's still: no replanned plan was taken
    _, planned = load_scene(str(stairs)).build(load_robot("template"))
    assert res.candidate is not None and res.candidate.steps == planned.steps
