"""The timing of a recording: phase lanes and bands of the nominal and the current plan.

``timing/nominal`` and ``timing/adapted`` are state lanes (standing grey,
double support green, single support blue) of the candidate plan and of the
plan as executed; ``timing/bands/*`` draw both plans' phases as bands over
time, as they stand at the current time, with a cursor at that time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import rerun as rr

from fapa.plan import Plan
from fapa.viz.sink import RecordingSink
from fapa.viz.style import BAND_LINES, DOUBLE_SUPPORT, SINGLE_SUPPORT, STANDING

STATE_COLOR = {"stand": STANDING, "ds": DOUBLE_SUPPORT, "ss": SINGLE_SUPPORT}
"""Colour of each phase state."""


def phase_changes(plan: Plan) -> tuple[np.ndarray, tuple[str, ...]]:
    """The phases of a plan as state changes: times [s] and states.

    States are ``"stand"`` (initial and final standing), ``"ds"`` (double
    support) and ``"ss"`` (single support); the last entry, ``""`` at the
    plan's end, closes the last phase. Zero-length phases are dropped.
    """
    starts = plan.start_times
    n = len(plan.steps)
    times = [0.0]
    states = ["stand"]
    for j in range(1, n):
        f = plan.steps[j]
        times += [float(starts[j]), float(starts[j] + f.t_ds)]
        states += ["ds", "ss" if j < n - 1 else "stand"]
    times.append(plan.duration)
    states.append("")
    out_t: list[float] = []
    out_s: list[str] = []
    for i, (t, s) in enumerate(zip(times, states, strict=True)):
        if i + 1 < len(times) and times[i + 1] <= t + 1e-9:
            continue  # zero-length phase
        if out_s and out_s[-1] == s:
            continue
        out_t.append(t)
        out_s.append(s)
    return np.asarray(out_t), tuple(out_s)


class TimingLog:
    """The timing lanes and bands of one recording.

    The lane ``timing/adapted`` follows the current plan: each phase change is
    recorded when a tick passes it (:meth:`advance`), so after the run the lane
    shows the timing as executed. Its rows are sent by :meth:`flush`.
    """

    def __init__(self, sink: RecordingSink) -> None:
        self._sink = sink
        self._plans: tuple[Plan, Plan] | None = None
        self._nominal_bands: Plan | None = None
        self._banded_changes = np.zeros(0)
        self._band_h = 0.0
        self._changes: tuple[np.ndarray, tuple[str, ...]] = (np.zeros(0), ())
        self._next_change = 0
        self.next_change_t = math.inf
        """Time of the current plan's next phase change [s] (inf: none)."""
        self._state = ""
        self._state_rows: list[tuple[float, str]] = []
        for lane in ("timing/nominal", "timing/adapted"):
            sink.static(
                lane,
                rr.StateConfiguration(
                    values=list(STATE_COLOR),
                    labels=["standing", "double support", "single support"],
                    colors=list(STATE_COLOR.values()),
                ),
            )
        sink.static(
            "timing/bands/now",
            rr.LineStrips2D.from_fields(
                radii=rr.Radius.ui_points(1.5), colors=(255, 255, 255, 255), draw_order=10.0
            ),
        )

    @property
    def pending(self) -> bool:
        """Whether phase changes wait to be sent."""
        return bool(self._state_rows)

    def log_nominal(self, plan: Plan) -> None:
        """The nominal (candidate) plan's lane ``timing/nominal``, whole."""
        times, states = phase_changes(plan)
        self._sink.send("timing/nominal", times, rr.StateChange.columns(state=list(states)))

    def log(self, t: float, nominal: Plan, current: Plan) -> None:
        """The timing of the nominal and current plans at time t [s] (nothing when unchanged)."""
        last = self._plans
        if last is not None and last[0] is nominal and last[1] is current:
            return
        self._plans = (nominal, current)
        self._set_current(t, current)
        changes = self._changes[0]
        if self._band_h == 0.0:
            self._band_h = max(nominal.duration, 1.0) / 25.0
            h = self._band_h
            self._sink.static(
                "timing/bands/labels",
                rr.Points2D(
                    [(-1.5 * h, 0.5 * h), (-1.5 * h, 1.9 * h)],
                    radii=rr.Radius.ui_points(0.5),
                    labels=["nominal", "adapted"],
                    show_labels=True,
                    colors=(220, 220, 220, 255),
                ),
            )
        self._sink.at(t)
        if nominal is not self._nominal_bands:
            self._nominal_bands = nominal
            self._sink.log("timing/bands/nominal", self._bands(nominal, 0.0))
        # A new plan object with the same timing (a position-only adaptation) draws nothing new.
        if not np.array_equal(changes, self._banded_changes):
            self._banded_changes = changes
            self._sink.log("timing/bands/adapted", self._bands(current, 1.4 * self._band_h))

    def _bands(self, plan: Plan, y0: float) -> rr.LineStrips2D:
        """A plan's phases as a band of height ``_band_h`` starting at y0, x = time [s].

        2D boxes are drawn as outlines only, so a band is filled with
        :data:`BAND_LINES` stacked horizontal lines per phase, each shortened by
        its radius at both ends so that neighbouring phases do not overlap.
        """
        times, states = phase_changes(plan)
        h = self._band_h
        r = 0.6 * h / BAND_LINES
        ys = y0 + (np.arange(BAND_LINES) + 0.5) * (h / BAND_LINES)
        keep = [i for i in range(len(states) - 1) if states[i]]
        t0, t1 = times[keep], times[np.add(keep, 1)]
        mid = 0.5 * (t0 + t1)
        a = np.repeat(np.minimum(t0 + r, mid), BAND_LINES)
        b = np.repeat(np.maximum(t1 - r, mid), BAND_LINES)
        y = np.tile(ys, len(keep))
        strips = np.stack([np.column_stack([a, y]), np.column_stack([b, y])], axis=1)  # (S, 2, 2)
        colors = np.repeat(np.array([STATE_COLOR[states[i]] for i in keep]), BAND_LINES, axis=0)
        return rr.LineStrips2D(strips, radii=r, colors=colors, draw_order=1.0)

    def _set_current(self, t: float, plan: Plan) -> None:
        times, states = phase_changes(plan)
        i = int(np.searchsorted(times, t + 1e-9, side="right"))
        now = states[i - 1] if i > 0 else ""
        if now != self._state:
            self._state = now
            self._state_rows.append((float(t), now))
        self._changes = (times, states)
        self._next_change = i
        self.next_change_t = float(times[i]) if i < len(times) else math.inf

    def advance(self, t: float) -> None:
        """Record the current plan's phase changes up to time t [s]."""
        times, states = self._changes
        i = self._next_change
        while i < len(times) and times[i] <= t + 1e-9:
            if states[i] != self._state:
                self._state = states[i]
                self._state_rows.append((float(times[i]), states[i]))
            i += 1
        self._next_change = i
        self.next_change_t = float(times[i]) if i < len(times) else math.inf

    def log_cursor(self, times: Sequence[float]) -> None:
        """The cursor of the bands at these times [s] (once the bands are drawn)."""
        if self._band_h > 0.0:
            h = self._band_h
            x = np.asarray(times)
            ends = [np.column_stack([x, np.full(len(x), y)]) for y in (-0.3 * h, 2.7 * h)]
            self._sink.send(
                "timing/bands/now", times, rr.LineStrips2D.columns(strips=np.stack(ends, axis=1))
            )

    def flush(self) -> None:
        """Send the phase changes recorded since the last flush to ``timing/adapted``."""
        if self._state_rows:
            self._sink.send(
                "timing/adapted",
                [r[0] for r in self._state_rows],
                rr.StateChange.columns(state=[r[1] for r in self._state_rows]),
            )
            self._state_rows.clear()
