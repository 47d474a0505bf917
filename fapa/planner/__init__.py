"""Footstep planning over the world's patches: a candidate plan from a start and a goal.

:func:`plan_footsteps` (weighted A* on a snapped footstep lattice, see
:mod:`fapa.planner.search`) is the scene generator ``"planner"``;
:func:`snap_walk` moves the ``"walk"`` generator's footsteps that miss their
patch onto it.
"""

from fapa.planner.params import PlannerParams, Pose
from fapa.planner.search import FootstepPlanner, plan_footsteps
from fapa.planner.snap import snap_walk

__all__ = ["FootstepPlanner", "PlannerParams", "Pose", "plan_footsteps", "snap_walk"]
