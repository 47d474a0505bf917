"""Helpers shared by the test modules."""

from __future__ import annotations

import numpy as np

from fapa.mpc import IsMpc, LipState, MpcParams
from fapa.plan import Plan


def nominal_states(plan: Plan, params: MpcParams) -> list[tuple[float, LipState]]:
    """(time, state) of a nominal IS-MPC walk of the template along the plan, every tick."""
    mpc = IsMpc(params)
    a0 = plan.anchor(0)
    st = LipState(a0 + [0, 0, params.rest_height], np.zeros(3), a0.copy())
    out = []
    for k in range(int(plan.duration / params.dt)):
        res = mpc.solve(mpc.build(st, plan, k * params.dt))
        assert res.found
        out.append((k * params.dt, st))
        st = st.advanced(params.eta, res.zmp_velocity, params.dt)
    return out
