"""Fixtures of the adaptation tests: FAPA per scene and pushed states, built once."""

from __future__ import annotations

import numpy as np
import pytest

from fapa.adaptation import AdaptResult, make_fapa
from fapa.mpc import MpcParams

from .cases import Case, kicked, later

try:  # optional: multithreaded BLAS on small IS-MPC solves is slower on a busy machine
    from threadpoolctl import threadpool_limits
except ImportError:  # pragma: no cover
    threadpool_limits = None


@pytest.fixture(scope="package", autouse=True)
def _single_threaded_blas():
    if threadpool_limits is None:  # pragma: no cover
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield


@pytest.fixture(scope="package")
def params(template):
    return MpcParams.for_robot(template)


@pytest.fixture(scope="package")
def solvers(template, scenes, params):
    """One F-FAPA (default) and one V-FAPA (default) per scene, built once."""
    return {
        name: {mode: make_fapa(template, world, params, mode) for mode in ("f-fapa", "v-fapa")}
        for name, (world, _) in scenes.items()
    }


@pytest.fixture(scope="package")
def pushed(template, scenes, params, solvers):
    """≥ 150 pushed states on the three scenes and their F-FAPA results.

    Most are kicks on the nominal walk; after half of the adaptations found,
    another kick 0.05–0.5 s later meets the overridden plan, so that the
    current plan differs from the candidate.
    """
    rng = np.random.default_rng(2024)
    out: list[tuple[Case, AdaptResult]] = []
    for scene in ("empty", "two-patches", "stairs"):
        fapa = solvers[scene]["f-fapa"]
        for _ in range(60):
            case = kicked(rng, scene, scenes, params)
            res = fapa.adapt(case.at)
            out.append((case, res))
            if res.found and res.adapted and rng.uniform() < 0.5:
                nxt = later(rng, case, res, scenes, params)
                if nxt is not None:
                    out.append((nxt, fapa.adapt(nxt.at)))
    return out
