"""Pushed states on nominal IS-MPC walks of the template robot (shared by the scripts here)."""

from __future__ import annotations

import numpy as np

from fapa.mpc import IsMpc, LipState, MpcParams
from fapa.plan import Plan
from fapa.robot import load_robot
from fapa.scene import load_scene
from fapa.world import World

ROBOT = load_robot("template")
MP = MpcParams.for_robot(ROBOT)
SCENES: dict[str, tuple[World, Plan]] = {
    n: load_scene(n).build(ROBOT) for n in ("empty", "two-patches", "stairs")
}
_NOMINAL: dict[str, list[tuple[float, LipState]]] = {}


def nominal(scene: str) -> list[tuple[float, LipState]]:
    """(t, state) of a nominal IS-MPC walk along the scene's plan, every tick."""
    if scene not in _NOMINAL:
        _, plan = SCENES[scene]
        mpc = IsMpc(MP)
        a0 = plan.anchor(0)
        st = LipState(a0 + [0, 0, MP.rest_height], np.zeros(3), a0.copy())
        out = []
        for k in range(int(plan.duration / MP.dt)):
            res = mpc.solve(mpc.build(st, plan, k * MP.dt))
            assert res.found
            out.append((k * MP.dt, st))
            st = st.advanced(MP.eta, res.zmp_velocity, MP.dt)
        _NOMINAL[scene] = out
    return _NOMINAL[scene]


def kicked(
    rng: np.random.Generator,
    scene: str,
    vmax: float = 0.3,
    t_range: tuple[float, float | None] = (1.0, None),
) -> tuple[World, Plan, float, LipState, np.ndarray]:
    """(world, plan, t, state, kick): a nominal state with a random horizontal velocity kick."""
    world, plan = SCENES[scene]
    traj = nominal(scene)
    lo = int(t_range[0] / MP.dt)
    hi = len(traj) if t_range[1] is None else int(t_range[1] / MP.dt)
    t, st = traj[int(rng.integers(lo, hi))]
    ang = rng.uniform(0, 2 * np.pi)
    dv = rng.uniform(0, vmax) * np.array([np.cos(ang), np.sin(ang), 0.0])
    return world, plan, t, LipState(st.com.copy(), st.com_velocity + dv, st.zmp.copy()), dv
