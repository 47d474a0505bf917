"""The layout a recording opens with, declared in code.

Left: the 3D scene (terrain, plans, robot) above the timing strips (nominal vs
adapted double/single support) and, in tabs, the current plan's timing bands
and the event log. Right: the time series (IS-MPC solve time, feasibility
margins, FAPA solve time and failures, tracking and estimation errors, contact forces).
"""

from __future__ import annotations

import rerun.blueprint as rrb

__all__ = ["run_blueprint"]


def run_blueprint() -> rrb.Blueprint:
    """The blueprint of a run recording (entity paths as written by :class:`RunRecorder`)."""
    scene = rrb.Spatial3DView(
        name="Scene",
        origin="/",
        contents=["world/**", "plan/**", "robot/**"],
    )
    timing = rrb.StateTimelineView(
        name="Timing: nominal vs adapted (green DS, blue SS)",
        origin="timing",
        contents=["timing/nominal", "timing/adapted"],
    )
    bands = rrb.Spatial2DView(name="Current plan timing [s]", origin="timing/bands")
    events = rrb.TextLogView(name="Events", origin="events")
    series = rrb.Vertical(
        rrb.TimeSeriesView(name="IS-MPC solve time [ms]", origin="mpc/solve_ms"),
        rrb.TimeSeriesView(
            name="Feasibility margins (9) [m]",
            origin="mpc/margin",
            plot_legend=rrb.PlotLegend(visible=True),
        ),
        rrb.Tabs(
            rrb.TimeSeriesView(name="FAPA solve time [ms]", origin="fapa/solve_ms"),
            rrb.TimeSeriesView(
                name="FAPA failures / adaptations (cumulative)",
                origin="fapa",
                contents=["fapa/failures", "fapa/adaptations"],
            ),
        ),
        rrb.Tabs(
            rrb.TimeSeriesView(name="Tracking errors [m]", origin="tracking"),
            rrb.TimeSeriesView(
                name="Estimate − truth [m, m/s]",
                origin="estimation",
                plot_legend=rrb.PlotLegend(visible=True),
            ),
        ),
        rrb.TimeSeriesView(name="Contact normal forces [N]", origin="forces"),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(scene, timing, rrb.Tabs(bands, events), row_shares=[6, 1, 1.4]),
            series,
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )
