"""F-FAPA: the footsteps stay on their candidate's patches; one NLP solve."""

from __future__ import annotations

from typing import ClassVar

from fapa.adaptation.names import Mode
from fapa.adaptation.problem import AdaptResult, FapaProblem
from fapa.adaptation.strategy import Fapa


class FFapa(Fapa):
    """Fixed-patch FAPA: :meth:`Fapa.solve` on the candidate's patches (14)."""

    mode: ClassVar[Mode] = "f-fapa"

    def _adapt(
        self,
        problem: FapaProblem,
        t0: float,
        deadline: float,
        soft_deadline: float | None = None,
    ) -> AdaptResult:
        return self.solve(problem, deadline)  # one assignment: no search to end early

    def _refine(self, problem: FapaProblem, t0: float, deadline: float) -> AdaptResult:
        return self.solve(problem, deadline)  # one assignment: the same as adapt
