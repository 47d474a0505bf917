"""The relaxation of the patch choice contains every option: hull rows and height bounds."""

from __future__ import annotations

import numpy as np

from fapa.adaptation import AdaptInput, make_fapa
from fapa.adaptation.problem import Z
from fapa.adaptation.relax import hull_rows

from .cases import nominal
from .stones import stones


def test_the_hull_rows_contain_every_options_polygon(template, params):
    world, _ = stones(template)
    fapa = make_fapa(template, world, params, "v-fapa")
    for k in range(len(world.patches)):
        opts = [k, *world.adjacent(k)]
        a, b = hull_rows(fapa.geometry, opts)
        for j in opts:
            assert np.all(world.patches[j].vertices @ a.T <= b + 1e-9)
        assert a.shape == (fapa.geometry.n_rows, 2)
    # A single option is its own patch.
    a, b = hull_rows(fapa.geometry, [3])
    p = world.patches[3]
    assert np.allclose(a[: len(p.b)], p.A) and np.allclose(b[: len(p.b)], p.b)


def test_a_relaxed_problem_keeps_assigned_heights_and_spans_the_options_heights(
    template, scenes, params
):
    world, plan = scenes["stairs"]
    fapa = make_fapa(template, world, params, "v-fapa")
    t, st = nominal("stairs", plan, params)[600]
    problem = fapa.build(AdaptInput(st, plan, plan, t))
    options = fapa.options(problem)
    rp = fapa.relaxation.problem(problem, options, options[0][:1], None)
    n = problem.n
    for i, opts in enumerate(options):
        lo, hi = rp.lbx[Z * n + i + 1], rp.ubx[Z * n + i + 1]
        zs = [world.patches[k].z for k in ([opts[0]] if i == 0 else opts)]
        if not problem.fixed[i]:
            assert (lo, hi) == (min(zs), max(zs))
    assert np.all(rp.x0 >= rp.lbx) and np.all(rp.x0 <= rp.ubx)
