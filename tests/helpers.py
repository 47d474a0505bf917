"""Helpers shared by the test modules."""

from __future__ import annotations

from typing import Any

import numpy as np

from fapa.mpc import IsMpc, LipState, MpcParams
from fapa.plan import Footstep, Plan
from fapa.telemetry import SoleFrame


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


def landings(result: Any) -> list[tuple[Footstep, SoleFrame]]:
    """(footstep, measured sole) at the middle of the double support after each landing.

    ``result`` is a :class:`fapa.run.RunResult` run with ``keep_ticks``.
    """
    plan, ticks = result.plan, result.ticks
    times = np.array([t.t for t in ticks])
    out = []
    for j in range(2, len(plan.steps)):
        f = plan.steps[j]
        t_check = plan.start_times[j] + 0.5 * f.t_ds
        k = int(np.argmin(np.abs(times - t_check)))
        if abs(times[k] - t_check) > 0.011:
            break
        out.append((f, next(s for s in ticks[k].sole_measured if s.side == f.side)))
    return out


LANDING_XY = 0.01  # [m] measured sole centre vs the planned footstep, horizontally
LANDING_Z = 0.005  # [m] vertically
LANDING_YAW = 0.02  # [rad]


def assert_landed_on_plan(result: Any, at_least: int) -> None:
    """At least ``at_least`` footsteps landed, each within the LANDING_* tolerances, loaded."""
    landed = landings(result)
    assert len(landed) >= at_least
    for f, sole in landed:
        assert np.linalg.norm(sole.position[:2] - f.position[:2]) < LANDING_XY
        assert abs(sole.position[2] - f.position[2]) < LANDING_Z
        assert abs(sole.yaw - f.theta) < LANDING_YAW
        assert sole.in_contact


def walk_scene(length: float, block: tuple[float, float] | None = None) -> str:
    """A scene file's text: a straight walk of ``length`` [m] along +x, 0.25 m steps.

    ``block`` = (x, lx) [m]: one flat block at z = 0, 3 m wide, centred at (x, 0)
    and ``lx`` long, before the ``[plan]`` table (none: the plan table only).
    """
    blocks = (
        ""
        if block is None
        else (f"\n[[blocks]]\nx = {block[0]}\ny = 0.0\nlx = {block[1]}\nly = 3.0\nz = 0.0\n")
    )
    return blocks + (
        f'\n[plan]\ngenerator = "walk"\nwaypoints = [[0.0, 0.0], [{length}, 0.0]]\n'
        "step_length = 0.25\nstep_width = 0.2\nt_ds = 0.4\nt_ss = 0.6\n"
    )
