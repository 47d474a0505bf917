"""FAPA in the loop: its schedule, the robust margin first, the plan it leaves, its summary."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from fapa.adaptation import DEFAULT_BUDGET_MS, AdaptationLoop, AdaptInput, VFapaBranch
from fapa.errors import InputError
from fapa.mpc import LipState

from .cases import nominal


def _count_refinements(monkeypatch) -> list[float]:
    """The t_k of every ``VFapaBranch.refine`` call from now on."""
    refined: list[float] = []
    refine = VFapaBranch.refine

    def counted(self, at, **kwargs):
        refined.append(at.t)
        return refine(self, at, **kwargs)

    monkeypatch.setattr(VFapaBranch, "refine", counted)
    return refined


def test_the_loop_runs_fapa_at_10_hz_or_at_once_when_the_margin_is_low(template, scenes, params):
    world, plan = scenes["empty"]
    loop = AdaptationLoop.create(template, world, params, "f-fapa", "default", plan)
    assert loop.horizon == 3
    assert not loop.due(3, 1.0)  # not scheduled
    assert not loop.due(10, 1.0)  # scheduled, but the plan is the candidate's, margin ample
    assert loop.due(20, 1e-3)  # scheduled, margin below 5 × trigger
    assert loop.due(23, 1e-4)  # below the trigger: at once
    t, st = nominal("empty", plan, params)[23]
    loop.step(AdaptInput(st, plan, plan, t))
    assert not loop.due(23, 1e-4)  # but once per tick


def test_a_push_is_adapted_and_counted_in_the_summary(template, scenes, params):
    world, plan = scenes["two-patches"]
    loop = AdaptationLoop.create(template, world, params, "v-fapa", "default", plan)
    t, st = nominal("two-patches", plan, params)[450]
    pushed = LipState(st.com, st.com_velocity + [-0.15, 0.0, 0.0], st.zmp)
    new, res = loop.step(AdaptInput(pushed, plan, plan, t))
    assert res.found and res.adapted, res.status
    assert new is not plan and new.steps[5].z == 0.0
    assert res.margin >= loop.robust_margin - 1e-6  # the robust plan was found first
    s = loop.summary()
    assert (s["mode"], s["solver"], s["solves"], s["adaptations"], s["failures"]) == (
        "v-fapa",
        "default",
        1,
        1,
        0,
    )
    assert s["nlp_solves"] == res.solves and s["solve_ms"]["max"] > 0.0
    assert s["solve_ms"]["max"] >= s["solve_ms"]["p95"] >= s["solve_ms"]["median"]
    assert s["budget_ms"] == DEFAULT_BUDGET_MS
    hopeless = LipState(st.com, st.com_velocity + [3.0, -2.0, 0.0], st.zmp)
    same, res = loop.step(AdaptInput(hopeless, new, plan, t))
    assert same is new and not res.found
    assert loop.summary()["failures"] == 1 and loop.failure_reasons == {res.status: 1}


def test_a_budget_must_be_a_positive_number_of_milliseconds(template, scenes, params):
    world, plan = scenes["empty"]
    for bad in (0.0, -5.0, math.nan):
        with pytest.raises(InputError, match="budget must be a positive number of ms"):
            AdaptationLoop.create(template, world, params, "v-fapa", "default", plan, bad)
    loop = AdaptationLoop.create(template, world, params, "v-fapa", "default", plan, math.inf)
    assert loop.budget == math.inf and loop.summary()["budget_ms"] == math.inf


def test_a_spent_budget_is_a_counted_failure_and_the_plan_is_kept(template, scenes, params):
    world, plan = scenes["two-patches"]
    loop = AdaptationLoop.create(template, world, params, "v-fapa", "default", plan, 1e-6)
    t, st = nominal("two-patches", plan, params)[450]
    pushed = LipState(st.com, st.com_velocity + [-0.15, 0.0, 0.0], st.zmp)
    new, res = loop.step(AdaptInput(pushed, plan, plan, t))
    assert new is plan and not res.found and "budget spent" in res.status
    assert not res.complete and loop.summary()["failures"] == 1
    assert loop.due(3, 1.0)  # cut by its budget: continued at the next tick, whatever the margin


def test_after_an_eps_margin_plan_the_trigger_holds_while_that_plan_is_feasible(
    template, scenes, params
):
    world, plan = scenes["empty"]
    loop = AdaptationLoop.create(template, world, params, "v-fapa", "default", plan, math.inf)
    t, st = nominal("empty", plan, params)[450]
    pushed = LipState(st.com, st.com_velocity + [-0.25, 0.0, 0.0], st.zmp)
    assert loop.due(451, -1e-3)
    new, res = loop.step(AdaptInput(pushed, plan, plan, t))
    assert res.found and res.margin < loop.robust_margin, res.status  # no robust plan
    assert not loop.due(452, 1e-5)  # held: the current plan is feasible
    assert loop.due(453, -1e-6)  # infeasible: at once
    assert loop.due(460, 1e-5)  # scheduled: the robust search again
    _, res = loop.step(AdaptInput(pushed, new, plan, t))  # (from the adapted plan it finds one)
    assert res.found and res.margin >= loop.robust_margin - 1e-6, res.status
    assert loop.due(461, 1e-5)  # no longer held


def test_scheduled_runs_refine_once_a_search_at_the_footstep_found_a_robust_plan(
    template, scenes, params, monkeypatch
):
    world, plan = scenes["two-patches"]
    loop = AdaptationLoop.create(template, world, params, "v-fapa", "default", plan, math.inf)
    refined = _count_refinements(monkeypatch)
    t, st = nominal("two-patches", plan, params)[450]
    pushed = LipState(st.com, st.com_velocity + [-0.15, 0.0, 0.0], st.zmp)
    assert loop.due(451, -1e-3)
    new, first = loop.step(AdaptInput(pushed, plan, plan, t))  # urgent: a search
    assert first.found and first.adapted and first.complete, first.status
    assert first.margin >= loop.robust_margin - 1e-6 and not refined
    assert not loop.due(455, 0.01) and loop.due(460, 0.01)  # scheduled: the plan differs
    before = loop.nlp_solves
    new, res = loop.step(AdaptInput(pushed, new, plan, t))
    assert refined == [t] and res.found and res.patches == first.patches, res.status
    assert loop.nlp_solves - before <= 2 * (1 + 1 + 2)  # two assignments, their retries
    assert loop.due(463, 1e-4)  # below the trigger: a search at once, never a refinement
    loop.step(AdaptInput(pushed, new, plan, t))
    assert refined == [t]


def test_with_a_budget_the_robust_search_has_a_share_of_the_soft_budget(
    template, scenes, params, monkeypatch
):
    world, plan = scenes["empty"]
    t, st = nominal("empty", plan, params)[450]
    pushed = LipState(st.com, st.com_velocity + [-0.25, 0.0, 0.0], st.zmp)  # no robust plan
    seen: list[tuple[float, float, float | None]] = []
    adapt = VFapaBranch.adapt

    def spy(self, at, deadline=math.inf, soft_deadline=None):
        seen.append((self.params.margin, deadline, soft_deadline))
        return adapt(self, at, deadline, soft_deadline)

    monkeypatch.setattr(VFapaBranch, "adapt", spy)
    loop = AdaptationLoop.create(template, world, params, "v-fapa", "default", plan)
    assert loop.budget == DEFAULT_BUDGET_MS * 1e-3 > loop.soft_budget > 0.0
    loop.step(AdaptInput(pushed, plan, plan, t))
    (m_r, end_r, soft_r), (m_e, end_e, soft_e) = seen  # the robust search, then the ε one
    assert m_r == loop.robust_margin and m_e == loop.fapa.params.margin
    assert soft_r == soft_e  # a search holding a plan ends at the soft budget
    assert soft_e - end_r == pytest.approx((1 - loop.robust_share) * loop.soft_budget, abs=1e-9)
    assert end_e - soft_e == pytest.approx(loop.budget - loop.soft_budget, abs=1e-9)
    seen.clear()
    loop = AdaptationLoop.create(template, world, params, "v-fapa", "default", plan, math.inf)
    loop.step(AdaptInput(pushed, plan, plan, t))
    assert [s[1:] for s in seen] == [(math.inf, math.inf)] * 2  # no budget: none of either


def test_a_run_that_holds_a_plan_when_a_deadline_ends_it_is_not_continued_at_once(
    template, scenes, params, monkeypatch
):
    world, plan = scenes["two-patches"]
    t, st = nominal("two-patches", plan, params)[450]
    pushed = LipState(st.com, st.com_velocity + [-0.15, 0.0, 0.0], st.zmp)
    adapt = VFapaBranch.adapt

    def cut(self, at, deadline=math.inf, soft_deadline=None):  # as if a deadline ended it
        return replace(adapt(self, at, deadline, soft_deadline), complete=False)

    monkeypatch.setattr(VFapaBranch, "adapt", cut)
    loop = AdaptationLoop.create(template, world, params, "v-fapa", "default", plan)
    assert loop.due(451, -1e-3)
    new, res = loop.step(AdaptInput(pushed, plan, plan, t))
    assert res.found and not res.complete and res.margin >= loop.robust_margin - 1e-6
    assert not loop.due(452, 0.01)  # its verified plan is in use: not continued at once
    # A robust plan settles the footstep: the next scheduled run refines.
    refined = _count_refinements(monkeypatch)
    assert loop.due(460, 0.01)
    loop.step(AdaptInput(pushed, new, plan, t))
    assert refined == [t]
