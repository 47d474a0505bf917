"""Feasibility-Aware Plan Adaptation (Sect. V of the paper): F-FAPA and V-FAPA.

At a time t_k with the measured LIP state, FAPA adapts the footsteps
l .. l+F of the current plan (l: the current step, see :mod:`fapa.plan`) —
positions x, y, z, yaw θ and timings T_ds, T_ss — so that the IS-MPC QP built
at t_k from the overridden plan is feasible, while staying close to the
candidate (original) plan. The caller overrides the plan with the result:
``plan = plan.override(res.l, res.subplan)`` when ``res.found and res.adapted``.

``make_fapa(robot, world, mpc_params, mode, solver)`` gives the strategy
(:class:`Fapa`): :class:`FFapa`, :class:`VFapaBranch` (the default V-FAPA:
branch and bound within a deadline), :class:`VFapaSearch` (enumeration) or
:class:`VFapaBonmin`. Where things live: the problem data in
:mod:`~fapa.adaptation.problem` and :mod:`~fapa.adaptation.build` (bounds
(13), (18)–(20)), the NLP's terms (cost, (12), (14), (16)–(17), (21)) in
:mod:`~fapa.adaptation.terms` stacked by :mod:`~fapa.adaptation.nlp`, the
CasADi solvers in :mod:`~fapa.adaptation.solvers` (called through their
buffers, :mod:`~fapa.adaptation.buffered`), what the branch and bound's
searches at one footstep share in :mod:`~fapa.adaptation.memory`, the
independent check of every solution (eq. (9) on the overridden plan) in
:mod:`~fapa.adaptation.check`, FAPA in the run loop in
:mod:`~fapa.adaptation.loop`.
"""

from fapa.adaptation.bonmin import VFapaBonmin
from fapa.adaptation.branch import VFapaBranch
from fapa.adaptation.factory import make_fapa
from fapa.adaptation.ffapa import FFapa
from fapa.adaptation.loop import DEFAULT_BUDGET_MS, AdaptationLoop
from fapa.adaptation.names import MODES, SOLVERS, FFapaSolver, Mode, VFapaSolver
from fapa.adaptation.problem import FIELDS, AdaptInput, AdaptResult, FapaParams, FapaProblem
from fapa.adaptation.strategy import Fapa
from fapa.adaptation.transition import transition_weight
from fapa.adaptation.vfapa import VFapa, VFapaSearch

__all__ = [
    "DEFAULT_BUDGET_MS",
    "FIELDS",
    "MODES",
    "SOLVERS",
    "AdaptInput",
    "AdaptResult",
    "AdaptationLoop",
    "FFapa",
    "FFapaSolver",
    "Fapa",
    "FapaParams",
    "FapaProblem",
    "Mode",
    "VFapa",
    "VFapaBonmin",
    "VFapaBranch",
    "VFapaSearch",
    "VFapaSolver",
    "make_fapa",
    "transition_weight",
]
