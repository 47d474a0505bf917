"""V-FAPA by bonmin (the MINLP) agrees with the enumeration."""

from __future__ import annotations

import numpy as np
import pytest

from fapa.adaptation import make_fapa

from .cases import kicked


def test_v_fapa_enumeration_and_bonmin_agree_on_the_assignment_and_the_cost(
    template, scenes, params, solvers
):
    rng = np.random.default_rng(11)
    agreed = changed = 0
    for scene, count in (("two-patches", 24), ("stairs", 12)):
        world, _ = scenes[scene]
        bonmin = make_fapa(template, world, params, "v-fapa", "bonmin")
        enum = solvers[scene]["v-fapa"]
        for _ in range(count):
            case = kicked(rng, scene, scenes, params, vmax=0.3, t_lo=2.5, t_hi=6.5)
            a = enum.adapt(case.at)
            b = bonmin.adapt(case.at)
            assert a.found == b.found, (a.status, b.status)
            if a.found:
                assert a.patches == b.patches, (a.status, b.status)
                assert a.cost == pytest.approx(b.cost, rel=1e-4, abs=1e-8)
                candidate = case.candidate.steps[a.l + 1 : a.l + len(a.subplan)]
                changed += a.patches != tuple(
                    world.patch_at((f.x, f.y), z=f.z).index for f in candidate
                )
            agreed += 1
    assert agreed >= 20
    assert changed >= 1  # some cases did change patches
