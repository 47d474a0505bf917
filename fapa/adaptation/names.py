"""Names of the adaptation modes and of their solvers, as ``Literal`` types."""

from __future__ import annotations

from typing import Literal, get_args

from fapa.errors import InputError

Mode = Literal["f-fapa", "v-fapa"]
"""Fixed patches (F-FAPA) or variable patches (V-FAPA)."""

FFapaSolver = Literal["default", "sqp", "ipopt"]
"""F-FAPA solvers: CasADi ``sqpmethod`` with DAQP, ipopt (the paper's), or
``"default"``: the SQP with ipopt as the fallback when it does not converge."""

VFapaSolver = Literal["default", "ipopt", "exhaustive", "bonmin"]
"""V-FAPA solvers: ``"default"`` and ``"ipopt"`` search the patch assignments by
branch and bound (each leaf an F-FAPA solve with that F-FAPA solver, each inner
node a convex relaxation of the patch choice); ``"exhaustive"`` enumerates
them all (pruned only by the cost bound); ``"bonmin"`` solves the paper's
MINLP (big-M (16)–(17))."""

NlpSolver = Literal["sqp", "ipopt", "bonmin"]
"""The CasADi solvers behind them (:mod:`fapa.adaptation.solvers`)."""

Formulation = Literal["fixed", "relaxed", "minlp"]
"""The NLP's patch constraints: ``"fixed"`` (14), heights known; ``"relaxed"``
(14) on a relaxation of the patch choice given as parameters, heights free
within bounds; ``"minlp"`` big-M (16)–(17) with binaries."""

MODES: tuple[Mode, ...] = get_args(Mode)
SOLVERS: dict[str, tuple[str, ...]] = {
    "f-fapa": get_args(FFapaSolver),
    "v-fapa": get_args(VFapaSolver),
}
"""Solver names per mode; ``"default"`` is the fastest exact one."""


def check_names(mode: str, solver: str) -> None:
    """Refuse an unknown mode or solver.

    Raises:
        InputError: the message names the valid choices.
    """
    if mode not in MODES:
        raise InputError(f"unknown FAPA mode {mode!r}; available: {', '.join(MODES)}")
    valid = SOLVERS[mode]
    if solver not in valid:
        raise InputError(f"unknown {mode} solver {solver!r}; available: {', '.join(valid)}")
