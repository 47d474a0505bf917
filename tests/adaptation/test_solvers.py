"""The CasADi solvers agree: ipopt and the default SQP give the same adapted plans."""

from __future__ import annotations

import numpy as np
import pytest

from fapa.adaptation import make_fapa

from .cases import values


def test_ipopt_and_the_default_solver_give_the_same_adapted_plans(template, scenes, params, pushed):
    ipopts = {
        name: make_fapa(template, world, params, "f-fapa", "ipopt")
        for name, (world, _) in scenes.items()
    }
    compared = 0
    for case, res in pushed[::3]:
        ref = ipopts[case.scene].adapt(case.at)
        assert ref.found == res.found, (res.status, ref.status)
        if not res.found:
            continue
        compared += 1
        # ipopt ends inside a bound by up to ~1e-4 when its multiplier is ~0.
        diff = np.abs(values(ref.subplan) - values(res.subplan))
        assert diff.max() < 5e-4, diff
        assert ref.cost == pytest.approx(res.cost, rel=1e-4, abs=1e-8)
    assert compared >= 25
