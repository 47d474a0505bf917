"""The reachability prefilter drops patches, never a feasible assignment."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import nominal_states

from fapa.adaptation import AdaptInput, make_fapa
from fapa.mpc import LipState

from .stones import stones


@pytest.fixture(scope="module")
def stone_world(template, params):
    world, plan = stones(template)
    return world, plan, nominal_states(plan, params)


def test_every_plan_the_enumeration_finds_uses_reachable_options(template, params, stone_world):
    world, plan, traj = stone_world
    enum = make_fapa(template, world, params, "v-fapa", "exhaustive")
    branch = make_fapa(template, world, params, "v-fapa", "default")
    rng = np.random.default_rng(4)
    found = dropped = 0
    for _ in range(20):
        t, st = traj[int(rng.integers(300, 800))]
        ang = rng.uniform(0.0, 2.0 * math.pi)
        dv = rng.uniform(0.0, 0.16) * np.array([math.cos(ang), math.sin(ang), 0.0])
        state = LipState(st.com, st.com_velocity + dv, st.zmp)
        problem = branch.build(AdaptInput(state, plan, plan, t))
        before = branch.options(problem)
        reach = branch.reach.filter(problem, before)
        dropped += sum(len(a) - len(b) for a, b in zip(before, reach.options, strict=True))
        res = enum.adapt(AdaptInput(state, plan, plan, t))
        if not res.found:
            continue
        found += 1
        for i, k in enumerate(res.patches):
            assert k in reach.options[i]
            if i:
                prev = reach.options[i - 1].index(res.patches[i - 1])
                assert reach.links[i - 1][prev, reach.options[i].index(k)]
    assert found >= 8
    assert dropped >= 20  # and it does drop patches


def test_completions_count_the_reachable_assignments(template, params, stone_world):
    world, plan, traj = stone_world
    branch = make_fapa(template, world, params, "v-fapa", "default")
    t, st = traj[451]
    problem = branch.build(AdaptInput(st, plan, plan, t))
    reach = branch.reach.filter(problem, branch.options(problem))
    count = 0
    for a in range(len(reach.options[0])):
        for b in np.flatnonzero(reach.links[0][a]):
            count += int(np.sum(reach.links[1][b]))
    assert reach.completions[0].sum() == count > 0


def test_a_footstep_left_without_options_leaves_none_to_the_footsteps_after_it(
    template, params, stone_world
):
    world, plan, traj = stone_world
    branch = make_fapa(template, world, params, "v-fapa", "default")
    t, st = traj[451]
    problem = branch.build(AdaptInput(st, plan, plan, t))
    options = branch.options(problem)
    i = next(i for i in range(len(options) - 1) if not problem.fixed[i])
    # only the patch farthest from the current footstep: out of reach
    far = np.linalg.norm(branch.reach.centres - problem.current[0, :2], axis=1)
    options[i] = [int(np.argmax(far))]
    reach = branch.reach.filter(problem, options)
    assert all(not o for o in reach.options[i:])
