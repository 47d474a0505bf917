"""Parameters of the footstep planner and the poses it plans between."""

from __future__ import annotations

import math
from dataclasses import dataclass

from fapa.plan import Side


@dataclass(frozen=True)
class Pose:
    """A planar pose: the midpoint between the two feet and their yaw.

    Attributes:
        x: x [m] (world).
        y: y [m] (world).
        theta: yaw [rad]; None leaves it free (goals and via points only).
    """

    x: float
    y: float
    theta: float | None = None

    def distance(self, x: float, y: float) -> float:
        """Planar distance from (x, y) [m]."""
        return math.hypot(self.x - x, self.y - y)


@dataclass(frozen=True)
class PlannerParams:
    """What the planner aims for and how long it may search, SI units.

    Attributes:
        step_length: nominal forward advance of a footstep [m].
        step_width: nominal lateral distance between the feet [m].
        t_ds: double support of every footstep [s].
        t_ss: single support of every footstep [s].
        first: the foot that lifts first.
        t_init: initial standing phase [s].
        final_stand: final standing phase [s].
        margin: every footstep centre lies at least this far inside its
            reduced patch [m].
        riser_clearance: the sole rectangle, at the footstep's yaw, keeps at
            least this distance from terrain higher than its patch [m]. The
            swing filter of the full-body plant holds the swing sole back
            while its footprint grown by 15 mm reaches higher terrain, and a
            held sole lands short. The patches are reduced by the foot radius
            (0.124 m for a 0.21 m × 0.13 m Talos sole), which a sole parallel
            to a riser clears by 19 mm but one turned by 0.2 rad by 8 mm:
            edges that border a riser up move in by what the sole at its yaw
            needs (nothing when parallel, so Talos' 0.25 m step still crosses
            a riser between two footsteps at the patch edges). 19 mm leaves 4
            mm of tracking error to the filter's 15 mm.
        comfort: footsteps closer than this to a reduced patch's edge pay an
            edge cost [m].
        goal_tolerance: largest distance of the final feet's midpoint from
            the goal [m].
        yaw_tolerance: largest yaw error of the final feet when the goal has a
            yaw [rad].
        via_tolerance: a via point is passed when the feet's midpoint comes
            this close [m].
        snap: largest distance a lattice target is moved to reach a patch [m].
        weight: inflation ε of the heuristic (weighted A*, cost ≤ ε × optimal).
        resolution: lattice cell of the closed set, position [m].
        yaw_resolution: lattice cell of the closed set, yaw [rad].
        max_expansions: the search gives up after expanding this many footsteps.
        time_limit: the search gives up after this wall time [s].
        w_step: cost of one footstep.
        w_height: cost per metre of height change [1/m].
        w_nominal: cost per metre of departure from the nominal step [1/m].
        w_yaw: cost per radian of yaw change [1/rad].
        w_heading: cost per radian of a footstep's yaw away from the heading
            the search aims for (the target's direction, or its yaw within two
            steps of it) [1/rad]; without it, a foot turned to the side reaches
            farther along a straight walk through the corner of region (12),
            and a plan may zigzag its yaw to take fewer steps.
        max_turn: largest yaw change between consecutive footsteps the planner
            plans, within the robot's bounds (which FAPA keeps to) [rad].
        turn_fraction: besides no yaw change and the change toward the heading,
            the search tries ± this fraction of the largest yaw change [-]; 0
            turns the feet only toward the heading (they still step sideways).
        w_edge: cost of a footstep on the edge of its reduced patch (falls
            linearly to 0 at ``comfort``).
    """

    step_length: float = 0.25
    step_width: float = 0.2
    t_ds: float = 0.4
    t_ss: float = 0.6
    first: Side = "left"
    t_init: float = 1.0
    final_stand: float = 1.0
    margin: float = 0.001
    riser_clearance: float = 0.019
    comfort: float = 0.04
    goal_tolerance: float = 0.1
    yaw_tolerance: float = 0.1
    via_tolerance: float = 0.2
    snap: float = 0.15
    weight: float = 3.0
    resolution: float = 0.03
    yaw_resolution: float = 0.1
    max_expansions: int = 20000
    time_limit: float = 5.0
    w_step: float = 1.0
    w_height: float = 4.0
    w_nominal: float = 1.5
    w_yaw: float = 1.0
    w_heading: float = 0.0
    max_turn: float = math.inf
    turn_fraction: float = 0.5
    w_edge: float = 0.3
