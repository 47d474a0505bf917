"""V-FAPA by branch and bound: the enumeration's plans, and a deadline it never overruns."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from helpers import nominal_states

from fapa.adaptation import AdaptInput, VFapaBranch, make_fapa
from fapa.adaptation import solve as nlp_solve
from fapa.adaptation.check import Checker
from fapa.adaptation.memory import geometry_key
from fapa.adaptation.strategy import BUDGET_SPENT
from fapa.mpc import LipState

from .cases import kicked, later, proxsuite_feasible
from .stones import stones

PUSH = np.array([-2.0, -1.0, 0.0]) / math.sqrt(5.0)


@pytest.fixture(scope="module")
def stone_world(template, params):
    world, plan = stones(template)
    return world, plan, nominal_states(plan, params)


def _kicked_at_451(stone_world, scale: float = 1.0) -> AdaptInput:
    """The stone world's nominal state at tick 451 kicked by 0.12 m/s (times ``scale``)
    at 0.75 π + 0.4: a search whose leaves run into (12)/(14)."""
    _, plan, traj = stone_world
    t, st = traj[451]
    ang = 0.75 * math.pi + 0.4
    kick = scale * 0.12 * np.array([math.cos(ang), math.sin(ang), 0.0])
    return AdaptInput(LipState(st.com, st.com_velocity + kick, st.zmp), plan, plan, t)


def _agree(a, b) -> None:
    assert a.found == b.found, (a.status, b.status)
    if a.found:
        assert a.patches == b.patches, (a.status, b.status)
        assert a.cost == pytest.approx(b.cost, rel=1e-4, abs=1e-8)


def test_on_small_worlds_it_finds_the_enumerations_assignment_and_cost(
    template, scenes, params, solvers
):
    rng = np.random.default_rng(3)
    compared = changed = adapted_plans = 0
    for scene in ("two-patches", "stairs"):
        world, _ = scenes[scene]
        enum = make_fapa(template, world, params, "v-fapa", "exhaustive")
        branch = solvers[scene]["v-fapa"]
        assert isinstance(branch, VFapaBranch)
        for _ in range(30):
            case = kicked(rng, scene, scenes, params, vmax=0.35)
            a = enum.adapt(case.at)
            _agree(a, branch.adapt(case.at))
            compared += 1
            cand = case.candidate.steps[a.l + 1 : a.l + len(a.subplan)]
            changed += a.found and a.patches != tuple(
                world.patch_at((f.x, f.y), z=f.z).index for f in cand
            )
            if a.found and a.adapted:
                # a later push on the adapted plan: the warm start is the previous assignment
                nxt = later(rng, case, a, scenes, params)
                if nxt is not None:
                    _agree(
                        enum.adapt(nxt.at),
                        branch.adapt(nxt.at),
                    )
                    adapted_plans += 1
    assert compared == 60 and adapted_plans >= 10
    assert changed >= 3  # some of them changed patches


def test_a_search_of_few_leaves_solves_them_in_the_order_of_their_bound_without_nodes(
    template, scenes, params, monkeypatch
):
    from fapa.adaptation.branch import RELAX_LEAVES
    from fapa.adaptation.tree import Search

    world, _ = scenes["two-patches"]
    branch = make_fapa(template, world, params, "v-fapa", "default")
    enum = make_fapa(template, world, params, "v-fapa", "exhaustive")
    solved: list[tuple[Search, tuple[int, ...]]] = []
    leaf = VFapaBranch._leaf

    def spy(self, s, combo, guess):
        solved.append((s, combo))
        leaf(self, s, combo, guess)

    def no_nodes(self, s, node):
        raise AssertionError("a node was expanded")

    monkeypatch.setattr(VFapaBranch, "_leaf", spy)
    monkeypatch.setattr(VFapaBranch, "_expand", no_nodes)
    rng = np.random.default_rng(11)
    searched = 0
    for _ in range(12):
        case = kicked(rng, "two-patches", scenes, params, vmax=0.35)
        solved.clear()
        _agree(enum.adapt(case.at), branch.adapt(case.at))
        if not solved:
            continue
        s = solved[0][0]
        assert s.reachable(()) < RELAX_LEAVES
        firsts = {branch.current_patches(s.problem), branch.memory.nearest(s.problem.t, 0.0)}
        order = [c for _, c in solved if c not in firsts]
        bound = [s.leaf_bound(c) for c in order]
        assert bound == sorted(bound)  # after the first ones, by their separable bound
        searched += len(order) > 1
    assert searched  # some searches went past their first leaf


def test_on_stepping_stones_it_agrees_with_the_enumeration_with_fewer_solves(
    template, params, stone_world
):
    world, plan, traj = stone_world
    enum = make_fapa(template, world, params, "v-fapa", "exhaustive")
    branch = make_fapa(template, world, params, "v-fapa", "default")
    solves = {"enum": 0, "branch": 0}
    moved = hopeless = 0
    for k in (451, 520, 650):
        for quarter in (0, 2, 4, 6):
            ang = quarter * math.pi / 4 + 0.4
            for kick in (0.1, 0.16):
                t, st = traj[k]
                dv = kick * np.array([math.cos(ang), math.sin(ang), 0.0])
                state = LipState(st.com, st.com_velocity + dv, st.zmp)
                a = enum.adapt(AdaptInput(state, plan, plan, t))
                b = branch.adapt(AdaptInput(state, plan, plan, t))
                _agree(a, b)
                solves["enum"] += a.solves
                solves["branch"] += b.solves
                hopeless += not a.found
                if a.found:
                    steps = plan.steps[a.l + 1 : a.l + len(a.subplan)]
                    moved += a.patches != tuple(
                        world.patch_at((f.x, f.y), z=f.z).index for f in steps
                    )
                    assert proxsuite_feasible(state, plan.override(b.l, b.subplan), t, params)
    assert moved >= 2 and hopeless >= 5  # patch changes and infeasible pushes among them
    assert 3 * solves["branch"] < solves["enum"]


class _Clock:
    """Records the start and end of every NLP solve and of every independent check."""

    def __init__(self, monkeypatch) -> None:
        self.solves: list[tuple[float, float]] = []
        self.checks: list[tuple[float, float]] = []
        run_nlp, check = nlp_solve.run_nlp, Checker.check

        def timed_run(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return run_nlp(*args, **kwargs)
            finally:
                self.solves.append((t0, time.perf_counter()))

        def timed_check(checker, *args, **kwargs):
            t0 = time.perf_counter()
            try:
                return check(checker, *args, **kwargs)
            finally:
                self.checks.append((t0, time.perf_counter()))

        monkeypatch.setattr(nlp_solve, "run_nlp", timed_run)
        monkeypatch.setattr(Checker, "check", timed_check)

    def after(self, spans: list[tuple[float, float]], deadline: float) -> float:
        """Time spent after the deadline inside these spans [s]."""
        return sum(max(0.0, b - max(a, deadline)) for a, b in spans)


def test_a_budget_too_small_gives_a_checked_plan_or_a_recorded_failure_never_late(
    template, params, stone_world, monkeypatch
):
    world, plan, traj = stone_world
    branch = make_fapa(template, world, params, "v-fapa", "default")
    checker = Checker(branch.geometry, params)
    t, st = traj[451]
    state = LipState(st.com, st.com_velocity + 0.16 * PUSH, st.zmp)
    clock = _Clock(monkeypatch)
    full = branch.adapt(AdaptInput(state, plan, plan, t))
    assert full.found and full.solves >= 6, full.status  # a search of several solves
    assert full.complete
    longest = max(b - a for a, b in clock.solves)
    outcomes = set()
    for share in (0.0, 0.1, 0.25, 0.5, 0.75):
        clock.solves.clear()
        clock.checks.clear()
        t0 = time.perf_counter()
        deadline = t0 + share * full.solve_time
        res = branch.adapt(AdaptInput(state, plan, plan, t), deadline=deadline)
        end = time.perf_counter()
        assert all(a < deadline for a, _ in clock.solves)  # no NLP solve starts late
        assert res.solves <= len(clock.solves)
        assert sum(b > deadline for _, b in clock.solves) <= 1  # one solve may straddle it
        longest = max([longest, *(b - a for a, b in clock.solves)])
        # Late by at most one NLP solve (the longest measured), besides the
        # independent check of its solution.
        late = end - deadline - clock.after(clock.checks, deadline)
        assert late <= longest, (share, late, longest)
        if res.found:
            new = plan.override(res.l, res.subplan)
            assert float(np.min(checker.mpc_margins(state, new, t))) >= 0.0
            assert proxsuite_feasible(state, new, t, params)
            outcomes.add("plan")
        else:
            assert BUDGET_SPENT in res.status and math.isnan(res.cost) and not res.complete
            assert res.subplan == plan.subplan(res.l, len(res.subplan) - 1)
            outcomes.add("failure")
    assert "failure" in outcomes  # the smallest budgets were too small to finish


def test_a_search_that_holds_a_plan_ends_at_the_soft_deadline_one_without_goes_on(
    template, params, stone_world, monkeypatch
):
    from fapa.adaptation.memory import SearchMemory

    world, plan, traj = stone_world
    checker = Checker(make_fapa(template, world, params, "v-fapa").geometry, params)
    t, st = traj[451]
    pushed = AdaptInput(LipState(st.com, st.com_velocity + 0.16 * PUSH, st.zmp), plan, plan, t)
    t, st = traj[451]
    hopeless = AdaptInput(LipState(st.com, st.com_velocity + 0.5 * PUSH, st.zmp), plan, plan, t)
    held: list[bool] = []  # per leaf of the branch and bound: a plan was held when it started
    leaf = VFapaBranch._leaf

    def spy(self, s, combo, guess):
        held.append(s.best is not None)
        return leaf(self, s, combo, guess)

    monkeypatch.setattr(VFapaBranch, "_leaf", spy)
    for solver in ("default", "exhaustive"):
        fapa = make_fapa(template, world, params, "v-fapa", solver)
        full = fapa.adapt(pushed)
        assert full.found and full.complete and full.solves >= 6, full.status
        none = fapa.adapt(hopeless)
        assert not none.found and none.complete, none.status
        for at, ref in ((pushed, full), (hopeless, none)):
            if solver == "default":
                fapa.memory = SearchMemory()  # the same search as the reference's
            held.clear()
            res = fapa.adapt(at, soft_deadline=time.perf_counter() - 1.0)
            if ref.found:
                # Ended by its first verified plan: nothing solved once it was held.
                assert res.found and not res.complete, res.status
                assert res.solves < ref.solves and not any(held)
                assert res.cost >= ref.cost - 1e-9
                new = plan.override(res.l, res.subplan)
                assert float(np.min(checker.mpc_margins(at.state, new, at.t))) >= 0.0
                assert proxsuite_feasible(at.state, new, at.t, params)
            else:
                # No plan: the soft deadline does not stop it; it runs to its end.
                assert not res.found and res.complete and res.solves == ref.solves


def test_after_a_robust_search_the_eps_search_starts_where_that_came_nearest(
    template, params, stone_world, monkeypatch
):
    world, plan, traj = stone_world
    enum = make_fapa(template, world, params, "v-fapa", "exhaustive")
    branch = make_fapa(template, world, params, "v-fapa", "default")
    firsts: list[tuple[tuple[int, ...], bool]] = []  # the first leaf, and if it gave a plan
    leaf = VFapaBranch._leaf

    def spy(self, s, combo, guess):
        first = self.params.margin == branch.params.margin and not s.solved
        leaf(self, s, combo, guess)
        if first:
            firsts.append((combo, s.best is not None))

    monkeypatch.setattr(VFapaBranch, "_leaf", spy)
    at_once = 0
    for kick, ang in ((0.12, math.pi + 0.4), (0.14, 1.25 * math.pi + 0.4)):
        t, st = traj[520]
        dv = kick * np.array([math.cos(ang), math.sin(ang), 0.0])
        at = AdaptInput(LipState(st.com, st.com_velocity + dv, st.zmp), plan, plan, t)
        robust = branch.with_margin(1.5e-3)
        assert not robust.adapt(at).found  # no robust plan: the ε-margin search follows
        near = branch.memory.nearest(t, branch.params.margin)
        assert near is not None and near != branch.current_patches(branch.build(at))
        firsts.clear()
        res = branch.adapt(at)
        assert [c for c, _ in firsts] == [near]  # before the current plan's patches
        _agree(enum.adapt(at), res)  # the order of the leaves, not the result
        at_once += firsts[0][1]
    assert at_once  # and a plan at the first solve


def test_a_nodes_relaxation_spans_the_options_its_completions_use(template, params, stone_world):
    from fapa.adaptation.tree import Search

    world, plan, traj = stone_world
    branch = make_fapa(template, world, params, "v-fapa", "default")
    rng = np.random.default_rng(5)
    checked = 0
    for k in (451, 520, 650, 700):
        t, st = traj[k]
        problem = branch.build(AdaptInput(st, plan, plan, t))
        reach = branch.reach.filter(problem, branch.options(problem))
        s = Search(problem, reach, branch.lower_bounds(problem, reach.options), math.inf)
        for _ in range(10):
            prefix: tuple[int, ...] = ()
            for _ in range(int(rng.integers(0, len(s.options)))):
                prefix = (*prefix, int(rng.choice(s.children(prefix))))
            leaves = s.completions(prefix)
            used = [sorted({c[i] for c in leaves}) for i in range(len(s.options))]
            assert [sorted(o) for o in s.forward(prefix)] == used
            checked += 1
    assert checked == 40


def test_a_child_that_reuses_its_parents_relaxation_gets_what_solving_it_gives(
    template, params, stone_world
):
    from fapa.adaptation.tree import Node, Search

    world, plan, traj = stone_world
    branch = make_fapa(template, world, params, "v-fapa", "default")
    reused = 0
    for k in (451, 520, 650, 700, 760):
        t, st = traj[k]
        problem = branch.build(AdaptInput(st, plan, plan, t))
        reach = branch.reach.filter(problem, branch.options(problem))
        s = Search(problem, reach, branch.lower_bounds(problem, reach.options), math.inf)
        root, _ = branch._relax(s, Node(0, 0.0, 0, 0, 0.0, ()), s.forward(()))
        assert root is not None
        _, x, deviation = root
        for c in s.children(()):
            opts = s.forward((c,))
            if x is None or not branch._fits(s, x, opts):
                continue
            branch.memory = type(branch.memory)()  # a solve from scratch
            own, _ = branch._relax(s, Node(0, 0.0, -1, 1, 0.0, (c,)), opts)
            assert own is not None
            assert own[2] == pytest.approx(deviation, rel=1e-4, abs=1e-7)
            reused += 1
    assert reused >= 3


def test_refine_solves_the_current_and_the_candidates_patches_and_no_others(
    template, params, stone_world
):
    world, plan, traj = stone_world
    enum = make_fapa(template, world, params, "v-fapa", "exhaustive")
    branch = make_fapa(template, world, params, "v-fapa", "default")
    t, st = traj[451]
    state = LipState(st.com, st.com_velocity + 0.16 * PUSH, st.zmp)
    first = branch.adapt(AdaptInput(state, plan, plan, t))
    assert first.found, first.status
    new = plan.override(first.l, first.subplan)
    home = enum.build(AdaptInput(state, new, plan, t)).patches
    assert first.patches != home  # the push moved footsteps to other stones
    later_t, later_st = traj[461]
    calm = LipState(later_st.com, later_st.com_velocity + 0.1 * PUSH, later_st.zmp)
    for fapa in (enum, branch):
        full = fapa.adapt(AdaptInput(calm, new, plan, later_t))
        res = fapa.refine(AdaptInput(calm, new, plan, later_t))
        assert res.found and res.patches in (first.patches, home), res.status
        assert res.cost >= full.cost - 1e-6 * max(1.0, full.cost)  # no better than a search
        assert res.solves <= 2 * (1 + 1 + 2)  # two assignments, their retries
        assert proxsuite_feasible(calm, new.override(res.l, res.subplan), later_t, params)
        late = fapa.refine(AdaptInput(calm, new, plan, later_t), deadline=time.perf_counter() - 1.0)
        assert not late.found and BUDGET_SPENT in late.status


def test_a_leaf_whose_first_footsteps_cannot_hold_spares_its_siblings(
    template, params, stone_world, monkeypatch
):
    from fapa.adaptation.memory import IMPOSSIBLE

    world = stone_world[0]
    enum = make_fapa(template, world, params, "v-fapa", "exhaustive")
    branch = make_fapa(template, world, params, "v-fapa", "default")
    cost: dict[tuple[int, ...], int] = {}  # the NLP solves of each leaf
    leaf = VFapaBranch._leaf

    def spy(self, s, combo, guess):
        n = s.solves
        leaf(self, s, combo, guess)
        cost[combo] = s.solves - n

    monkeypatch.setattr(VFapaBranch, "_leaf", spy)
    at = _kicked_at_451(stone_world)
    res = branch.adapt(at)
    _agree(enum.adapt(at), res)
    memory = branch.memory
    prefixes = {
        key[-1][1]
        for key, v in memory.impossible.items()
        if v > IMPOSSIBLE and key[-1][0] == "relaxed" and len(key[-1][1]) == len(res.patches) - 1
    }
    assert prefixes  # some first footsteps found impossible on a leaf's test
    problem = branch.build(at)
    spared = 0
    for combo, n in cost.items():
        if combo[:-1] not in prefixes:
            continue
        assert not branch.solve(branch.with_patches(problem, combo)).found  # rightly skipped
        own = memory.violation((*geometry_key(problem, ())[:-1], combo))
        spared += n == 0 and own is None  # skipped for its first footsteps alone
    assert spared


def test_a_siblings_test_a_deadline_cut_is_made_by_the_next_search(
    template, params, stone_world, monkeypatch
):
    import fapa.adaptation.branch as branch_module
    from fapa.adaptation.memory import IMPOSSIBLE
    from fapa.adaptation.tree import Search

    world = stone_world[0]
    enum = make_fapa(template, world, params, "v-fapa", "exhaustive")
    branch = make_fapa(template, world, params, "v-fapa", "default")
    at = _kicked_at_451(stone_world)
    real = branch_module.geometric_violation
    cut: list[bool] = []  # the deadline comes right after a leaf's test that fails

    def leaf_test(nlps, problem, *args, **kwargs):
        v = real(nlps, problem, *args, **kwargs)
        if v > IMPOSSIBLE and kwargs.get("form", "fixed") == "fixed":
            cut.append(True)
        return v

    late = Search.late

    def deadline(self):
        if cut:
            self.timed_out = True
        return late(self)

    monkeypatch.setattr(branch_module, "geometric_violation", leaf_test)
    monkeypatch.setattr(Search, "late", deadline)
    first = branch.adapt(at)
    assert cut and not first.complete
    left = [k for k in branch.memory.suspects if k[-1][0] == "relaxed"]
    assert len(left) == 1  # the siblings' test, left to the next search
    prefix = left[0][-1][1]
    monkeypatch.setattr(branch_module, "geometric_violation", real)
    cut.clear()
    events: list[tuple[str, tuple[int, ...]]] = []  # ("test", prefix) or ("solve", leaf)
    siblings, leaf = VFapaBranch._prefix_impossible, VFapaBranch._leaf

    def spy_siblings(self, s, p, rho, x):
        events.append(("test", p))
        siblings(self, s, p, rho, x)

    def spy_leaf(self, s, combo, guess):
        n = s.solves
        leaf(self, s, combo, guess)
        if s.solves > n and combo[:-1] == prefix:
            events.append(("solve", combo))

    monkeypatch.setattr(VFapaBranch, "_prefix_impossible", spy_siblings)
    monkeypatch.setattr(VFapaBranch, "_leaf", spy_leaf)
    res = branch.adapt(at)
    _agree(enum.adapt(at), res)
    assert not branch.memory.suspects
    mine = [e for e in events if e[0] == "solve" or e[1] == prefix]
    assert mine and mine[0] == ("test", prefix)  # made before any sibling was solved


def test_a_geometric_test_whose_solve_failed_is_not_made_again(
    template, params, stone_world, monkeypatch
):
    import fapa.adaptation.branch as branch_module

    world = stone_world[0]
    branch = make_fapa(template, world, params, "v-fapa", "default")
    at = _kicked_at_451(stone_world)
    tests = [0]

    def failing(*args, **kwargs):  # as the SQP at its iteration limit
        tests[0] += 1
        return math.nan

    monkeypatch.setattr(branch_module, "geometric_violation", failing)
    branch.adapt(at)
    made = tests[0]
    assert made  # the leaves off (12)/(14) asked for tests
    # The next search at this footstep, from a slightly different state (its
    # leaves are solved again: they are not the same problem's).
    nxt = _kicked_at_451(stone_world, 1.02)
    res = branch.adapt(nxt)
    assert res.solves and tests[0] == made  # none made again


def test_a_leaf_whose_own_test_failed_still_knows_its_first_footsteps_impossible(
    template, params, stone_world, monkeypatch
):
    from fapa.adaptation.memory import IMPOSSIBLE

    world = stone_world[0]
    branch = make_fapa(template, world, params, "v-fapa", "default")
    branch.adapt(_kicked_at_451(stone_world))
    memory = branch.memory
    prefixes = {
        key[-1][1]
        for key, v in memory.impossible.items()
        if v > IMPOSSIBLE and key[-1][0] == "relaxed"
    }
    assert prefixes
    cost: dict[tuple[int, ...], int] = {}
    leaf = VFapaBranch._leaf

    def spy(self, s, combo, guess):
        if combo[:-1] in prefixes:  # as if its own test had failed
            memory.mark((*s.where, combo), math.nan)
        n = s.solves
        leaf(self, s, combo, guess)
        cost[combo] = s.solves - n

    monkeypatch.setattr(VFapaBranch, "_leaf", spy)
    nxt = _kicked_at_451(stone_world, 1.02)
    branch.adapt(nxt)
    spared = [c for c in cost if c[:-1] in prefixes]
    assert spared and all(cost[c] == 0 for c in spared)


def test_a_search_without_a_plan_solves_each_relaxation_once_and_reaches_a_plan_sooner(
    template, params, stone_world, monkeypatch
):
    """Relaxations at a hundred times ρ at once, nodes whose relaxed solution violates (21)
    deferred while no plan is held: the first plan in far fewer solves (33-38 before on
    these pushes), the same plan as the enumeration when run to the end."""
    world, plan, traj = stone_world
    enum = make_fapa(template, world, params, "v-fapa", "exhaustive")
    relaxed: list[float] = []  # the elastic weight of every relaxation solve with (21)
    run_nlp = nlp_solve.run_nlp

    def spy(nlps, problem, name, rho, bound, x0=None, form="fixed"):
        if form == "relaxed" and np.all(np.isfinite(bound)):
            relaxed.append(rho)
        return run_nlp(nlps, problem, name, rho, bound, x0, form)

    monkeypatch.setattr(nlp_solve, "run_nlp", spy)
    first = 0
    for k, quarter, kick in ((451, 3, 0.12), (520, 4, 0.11), (700, 5, 0.12)):
        t, st = traj[k]
        ang = quarter * math.pi / 4 + 0.4
        dv = kick * np.array([math.cos(ang), math.sin(ang), 0.0])
        at = AdaptInput(LipState(st.com, st.com_velocity + dv, st.zmp), plan, plan, t)
        branch = make_fapa(template, world, params, "v-fapa", "default")
        relaxed.clear()
        res = branch.adapt(at, soft_deadline=time.perf_counter() - 1.0)  # to its first plan
        assert res.found and not res.complete, res.status
        first += res.solves
        assert relaxed and all(r == 100.0 * branch.params.elastic_weight for r in relaxed)
        assert f"{len(relaxed)} relaxations" in res.status  # one solve each
        full = make_fapa(template, world, params, "v-fapa", "default").adapt(at)
        _agree(enum.adapt(at), full)
        assert full.solves <= 25, full.status
    assert first <= 45  # 104 before
