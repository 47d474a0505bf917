"""The FAPA strategy of a mode and solver name.

A new strategy is one more subclass of :class:`~fapa.adaptation.strategy.Fapa`
(or of :class:`~fapa.adaptation.vfapa.VFapa`, which gives the patch options
and the lower bounds of their cost) implementing ``_adapt``, its solver name
in :mod:`fapa.adaptation.names` and one row of the table here.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

from fapa.adaptation.bonmin import VFapaBonmin
from fapa.adaptation.branch import VFapaBranch
from fapa.adaptation.ffapa import FFapa
from fapa.adaptation.names import check_names
from fapa.adaptation.problem import FapaParams
from fapa.adaptation.strategy import Fapa
from fapa.adaptation.vfapa import VFapaSearch
from fapa.mpc import MpcParams
from fapa.robot import RobotParams
from fapa.world import World

_STRATEGIES: dict[tuple[str, str], Callable[..., Fapa]] = {
    ("f-fapa", "default"): partial(FFapa, attempts=("sqp", "ipopt")),
    ("f-fapa", "sqp"): partial(FFapa, attempts=("sqp",)),
    ("f-fapa", "ipopt"): partial(FFapa, attempts=("ipopt",)),
    ("v-fapa", "default"): partial(VFapaBranch, attempts=("sqp", "ipopt")),
    ("v-fapa", "ipopt"): partial(VFapaBranch, attempts=("ipopt",)),
    ("v-fapa", "exhaustive"): partial(VFapaSearch, attempts=("sqp", "ipopt")),
    ("v-fapa", "bonmin"): partial(VFapaBonmin, attempts=("ipopt",)),
}
"""Strategy and NLP solvers (of :meth:`Fapa.solve`, in order) per (mode, solver name)."""


def make_fapa(
    robot: RobotParams,
    world: World,
    mpc_params: MpcParams,
    mode: str = "f-fapa",
    solver: str = "default",
    params: FapaParams | None = None,
) -> Fapa:
    """The FAPA strategy for one robot, world and IS-MPC parametrization.

    Args:
        robot: gait parameters (kinematic region, bounds (12)–(13)).
        world: the patches.
        mpc_params: the IS-MPC parameters (δ, horizons, η, box).
        mode: one of :data:`fapa.adaptation.MODES`.
        solver: one of ``SOLVERS[mode]``: F-FAPA ``"sqp"``, ``"ipopt"`` or
            ``"default"`` (the SQP, ipopt when it does not converge); V-FAPA
            ``"default"`` / ``"ipopt"`` (branch and bound, each assignment an
            F-FAPA solve with that solver), ``"exhaustive"`` (enumeration of the
            assignments) or ``"bonmin"`` (the MINLP).
        params: FAPA parameters.

    Raises:
        InputError: unknown mode or solver (the message lists the valid ones),
            or a horizon below 1.
    """
    check_names(mode, solver)
    return _STRATEGIES[mode, solver](robot, world, mpc_params, solver=solver, params=params)
