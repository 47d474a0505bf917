"""Outcomes of a sweep run and the criterion of a run that survived its push."""

from __future__ import annotations

from fapa.run import OUTCOMES

RUN_OUTCOMES = (*OUTCOMES, "timeout")
"""Outcomes of a sweep run: those of :func:`fapa.run.run` plus ``timeout``."""

SURVIVED = "completed"
"""The outcome of a run that survived its push."""

SURVIVAL_RULE = (
    "outcome `completed` (on a full-body plant: not fallen when the run stops, "
    "IS-MPC infeasibility carried through)"
)
"""The criterion of :func:`survived` in words, for the summary table."""


def survived(outcome: str) -> bool:
    """Whether a run with this outcome survived its push: it reached its stop time.

    On the template that means no infeasible IS-MPC QP (the paper's criterion);
    on a full-body plant, not fallen (the physics' criterion).

    The one place the sweep decides survival; bisection, the tolerated push and
    the tables all follow the ``survived`` column this sets.
    """
    return outcome == SURVIVED
