"""Tests of fapa.viz.timing: phase changes of a plan and the timing lanes as executed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from recordings import FOOT_LENGTH, FOOT_WIDTH, rows_of, small_plan, small_world, tick_at

from fapa.viz.recorder import RunRecorder
from fapa.viz.timing import phase_changes


def test_the_adapted_timing_lane_records_the_phases_as_executed(tmp_path: Path) -> None:
    world = small_world()
    nominal = small_plan(world)
    # At 1.2 s (single support of step 1) the plan is adapted: step 2's double support shortens.
    adapted = nominal.with_step(2, t_ds=0.05)
    path = tmp_path / "timing.rrd"
    with RunRecorder(path, foot_length=FOOT_LENGTH, foot_width=FOOT_WIDTH, flush_every=13) as rec:
        rec.log_candidate_plan(nominal)
        for k in range(1, 201):
            t = 0.01 * k
            if k == 120:
                rec.log_plan(t, adapted, executed=2, adapted=range(2, 4))
            rec.log_tick(tick_at(t, nominal, False))
    times, _ = phase_changes(adapted)
    assert rows_of(path, "/timing/nominal", "StateChange:state") == len(phase_changes(nominal)[0])
    # every change up to 2 s, each once (the adaptation changes no phase at 1.2 s)
    assert rows_of(path, "/timing/adapted", "StateChange:state") == int(np.sum(times <= 2.0))
    assert rows_of(path, "/timing/bands/adapted", "LineStrips2D:strips") == 2


def test_phase_changes_follow_the_plan_conventions() -> None:
    plan = small_plan(small_world())
    times, states = phase_changes(plan)
    assert states[0] == "stand" and states[-1] == ""
    assert times[1] == pytest.approx(plan.t_init) and states[1] == "ds"
    assert states[2] == "ss" and times[2] == pytest.approx(plan.t_init + plan.steps[1].t_ds)
    assert states[-2] == "stand"  # the final standing phase
    assert times[-1] == pytest.approx(plan.duration)
    assert np.all(np.diff(times) > 0)
    for t0, s in zip(times[:-1], states[:-1], strict=True):
        if s in ("ds", "ss"):
            assert plan.phase_at(t0 + 1e-6).in_double_support == (s == "ds")
