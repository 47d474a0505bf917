"""What one search leaves the next: the same plans with fewer solves; impossible stays impossible."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import nominal_states

from fapa.adaptation import AdaptInput, make_fapa
from fapa.adaptation.memory import IMPOSSIBLE, SearchMemory, geometric_violation
from fapa.mpc import LipState

from .stones import stones


@pytest.fixture(scope="module")
def stone_world(template, params):
    world, plan = stones(template)
    return world, plan, nominal_states(plan, params)


def _pushed(traj, k, kick, ang):
    t, st = traj[k]
    dv = kick * np.array([math.cos(ang), math.sin(ang), 0.0])
    return t, LipState(st.com, st.com_velocity + dv, st.zmp)


def test_searches_at_one_footstep_return_what_fresh_ones_do_with_fewer_solves(
    template, params, stone_world
):
    world, plan, traj = stone_world
    kept = make_fapa(template, world, params, "v-fapa")
    fresh = make_fapa(template, world, params, "v-fapa")
    solves = {"kept": 0, "fresh": 0}
    found = impossible = 0
    for k0, ang in ((451, 3.6), (520, 0.9), (650, 2.2)):
        for j in range(6):  # ticks 20 ms apart within one step, the same push
            t, state = _pushed(traj, k0 + 2 * j, 0.14, ang)
            a = kept.adapt(AdaptInput(state, plan, plan, t))
            fresh.memory = SearchMemory()
            b = fresh.adapt(AdaptInput(state, plan, plan, t))
            assert a.l == b.l and a.found == b.found, (a.status, b.status)
            if a.found:
                found += 1
                assert a.patches == b.patches, (a.status, b.status)
                assert a.cost == pytest.approx(b.cost, rel=1e-4, abs=1e-8)
            solves["kept"] += a.solves
            solves["fresh"] += b.solves
        impossible += sum(v > IMPOSSIBLE for v in kept.memory.impossible.values())
    assert found >= 6
    assert solves["kept"] < 0.8 * solves["fresh"]
    assert impossible  # some choices were found impossible on the way


def test_a_choice_found_impossible_has_no_plan_in_another_state(template, params, stone_world):
    world, plan, traj = stone_world
    fapa = make_fapa(template, world, params, "v-fapa")
    t, state = _pushed(traj, 451, 0.16, 3.6)
    fapa.adapt(AdaptInput(state, plan, plan, t))
    impossible = [
        key[-1]
        for key, v in fapa.memory.impossible.items()
        if v > IMPOSSIBLE and isinstance(key[-1][0], int)
    ]
    assert impossible  # leaves (not relaxations) found impossible
    t2, st2 = traj[455]  # unpushed, 40 ms later: the same footstep l
    problem = fapa.build(AdaptInput(st2, plan, plan, t2))
    assert problem.l == fapa.memory.l
    rho = fapa.params.elastic_weight * 100
    for combo in impossible:
        sub = fapa.with_patches(problem, combo)
        assert not fapa.solve(sub).found
        assert geometric_violation(fapa.nlps, sub, "sqp", rho, sub.x0) > IMPOSSIBLE
    # The nominal plan's own patches are possible.
    assert geometric_violation(fapa.nlps, problem, "sqp", rho, problem.x0) <= IMPOSSIBLE


def test_the_memory_forgets_when_the_current_footstep_changes():
    memory = SearchMemory()
    memory.at(3).keep(("leaf", (1, 2)), np.zeros(4))
    memory.at(3).mark(("x",), 0.1)
    assert memory.at(3).start(("leaf", (1, 2))) is not None
    assert memory.at(3).violation(("x",)) == 0.1
    assert memory.at(4).start(("leaf", (1, 2))) is None
    assert memory.violation(("x",)) is None


def test_the_eps_search_is_pointed_where_a_search_at_a_larger_margin_came_nearest():
    memory = SearchMemory().at(3)
    robust = 1.5e-3
    memory.near(1.0, robust, (1, 1), 1.0e-3, 0.5)
    memory.near(1.0, robust, (2, 2), 1.0e-4, 0.9)
    memory.near(1.0, robust, (3, 3), 2.0e-3, 0.1)  # cheapest, but missed by more than 1.49 mm
    memory.near(2.0, robust, (4, 4), 1.0e-6, 0.0)  # another t_k
    # Of the misses within the margins' difference, the cheapest:
    assert memory.nearest(1.0, 1e-5) == (1, 1)
    assert memory.nearest(1.0, 1.2e-3) == (2, 2)  # within 0.3 mm: (2, 2) alone
    # None within it: the least violating.
    assert memory.nearest(1.0, 1.45e-3) == (2, 2)
    memory.near(1.0, robust, (5, 5), 5.0e-5, 0.7)
    assert memory.nearest(1.0, 1.46e-3) == (5, 5)
    # Only searches at a larger margin, at the same t_k, at this footstep count.
    assert memory.nearest(1.0, robust) is None
    assert memory.nearest(3.0, 1e-5) is None
    assert memory.at(4).nearest(1.0, 1e-5) is None


def test_a_failed_geometric_test_is_known_as_tried():
    memory = SearchMemory().at(2)
    assert memory.violation("a") is None  # not tested
    memory.mark("a", math.nan)
    v = memory.violation("a")
    assert v is not None and math.isnan(v)  # tested: not again, not impossible
    assert memory.at(3).violation("a") is None  # forgotten at the next footstep
