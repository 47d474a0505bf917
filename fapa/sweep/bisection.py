"""Bisection on the push magnitude, replayed from the recorded outcomes.

Survival is assumed monotone in the magnitude: ``lo`` runs first (if it fails
the case tolerates nothing), then ``hi`` (if it survives the case tolerates at
least ``hi``), then [lo, hi] is halved until ``hi − lo ≤ tol``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass


def halvings(width: float, tol: float) -> int:
    """Halvings of an interval of ``width`` until it is at most ``tol`` wide."""
    n = 0
    while width > tol:
        width *= 0.5
        n += 1
    return n


@dataclass(frozen=True)
class Bisection:
    """Bisection on the push magnitude.

    Attributes:
        lo: lower bound [m/s²] (≥ 0).
        hi: upper bound [m/s²] (> lo).
        tol: stop when hi − lo ≤ tol [m/s²] (> 0).
    """

    lo: float
    hi: float
    tol: float

    @property
    def max_runs(self) -> int:
        """Runs of a bisection at most: lo, hi and the halvings."""
        return 2 + halvings(self.hi - self.lo, self.tol)


@dataclass(frozen=True)
class BisectionState:
    """Where a bisection stands given the runs so far.

    Attributes:
        next: the magnitude to run next [m/s²], or None when finished.
        lo: largest magnitude known to survive [m/s²], or None (lo not run or failed).
        hi: smallest magnitude known to fail [m/s²], or None.
        remaining: runs left at most.
    """

    next: float | None
    lo: float | None
    hi: float | None
    remaining: int


def bisection_state(b: Bisection, known: Mapping[float, bool]) -> BisectionState:
    """Replay a bisection over the known outcomes (magnitude → survived).

    The sequence of magnitudes is a function of the outcomes only, so a
    bisection resumes exactly from its recorded runs.
    """
    if b.lo not in known:
        return BisectionState(b.lo, None, None, b.max_runs)
    if not known[b.lo]:
        return BisectionState(None, None, b.lo, 0)
    if b.hi not in known:
        return BisectionState(b.hi, b.lo, None, b.max_runs - 1)
    if known[b.hi]:
        return BisectionState(None, b.hi, None, 0)
    lo, hi = b.lo, b.hi
    while hi - lo > b.tol:
        mid = 0.5 * (lo + hi)
        if mid not in known:
            return BisectionState(mid, lo, hi, halvings(hi - lo, b.tol))
        if known[mid]:
            lo = mid
        else:
            hi = mid
    return BisectionState(None, lo, hi, 0)
