"""F-FAPA: no adaptation when none is needed."""

from __future__ import annotations

from fapa.adaptation import AdaptInput

from .cases import nominal


def test_an_undisturbed_walk_is_not_adapted(scenes, params, solvers):
    for scene in ("empty", "stairs"):
        _, plan = scenes[scene]
        traj = nominal(scene, plan, params)
        for k in range(50, len(traj), 170):
            t, st = traj[k]
            res = solvers[scene]["f-fapa"].adapt(AdaptInput(st, plan, plan, t))
            assert res.found, res.status
            assert not res.adapted and res.cost < 1e-10
            assert res.margin >= 0.0
