"""Events of a recording: pushes (an arrow while they act) and FAPA solves.

``robot/push`` shows a push while it acts; ``fapa/{solve_ms,failures,adaptations}``
are time series (cumulative counts), buffered and sent as columns every
``capacity`` solves and at :meth:`EventLog.flush` (one ``log`` call costs about
as much as a tick's own work); ``events`` logs pushes and FAPA failures.
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr

from fapa.sim.push import Push
from fapa.viz.sink import RecordingSink
from fapa.viz.style import ADAPTED, PUSH, PUSH_SCALE, PUSH_SHOW_MIN


class EventLog:
    """Pushes and FAPA solves of one recording.

    Args:
        sink: where to log.
        capacity: FAPA solves buffered before their series are sent.
    """

    def __init__(self, sink: RecordingSink, capacity: int = 64) -> None:
        self._sink = sink
        self._capacity = capacity
        self._fapa_rows: list[tuple[float, float, float, float]] = []
        self._push_key: tuple[float, float, tuple[float, ...]] | None = None
        self._push_clear_t = -math.inf
        self._fapa_failures = 0
        self._fapa_adaptations = 0
        sink.series("fapa/solve_ms", "FAPA solve [ms]", (255, 170, 60, 255))
        sink.series("fapa/failures", "FAPA failures", ADAPTED)
        sink.series("fapa/adaptations", "plan adaptations", (255, 170, 60, 255))

    def log_push(self, t: float, push: Push, point: np.ndarray, force: float | None = None) -> None:
        """A push at time t [s]: an arrow ending at ``point`` while it acts, and an event.

        See :meth:`fapa.viz.recorder.RunRecorder.log_push` for the arguments.
        """
        magnitude, duration = push.magnitude, push.duration
        d = np.asarray(push.direction, dtype=float).reshape(3)
        key = (float(magnitude), float(duration), tuple(np.round(d, 9)))
        ongoing = key == self._push_key and t < self._push_clear_t
        vector = PUSH_SCALE * float(magnitude) * d
        label = f"push {magnitude:.1f} m/s² for {duration * 1e3:.0f} ms"
        if force is not None:
            label += f" ({force:.0f} N)"
        self._sink.at(t)
        self._sink.log(
            "robot/push",
            rr.Arrows3D(
                vectors=[vector],
                origins=[np.asarray(point, dtype=float).reshape(3) - vector],
                colors=PUSH,
                radii=0.015,
                labels=[label],
                show_labels=True,
            ),
        )
        if ongoing:
            return
        self._push_key = key
        self._push_clear_t = float(t) + max(float(duration), PUSH_SHOW_MIN)
        dtxt = ", ".join(f"{c:.2f}" for c in d)
        self._sink.log("events", rr.TextLog(f"{label} along ({dtxt}) at t={t:.2f} s", level="WARN"))
        self._sink.at(self._push_clear_t)
        self._sink.log("robot/push", rr.Clear(recursive=False))

    def log_fapa(self, t: float, solve_ms: float, success: bool, adapted: bool) -> None:
        """One FAPA solve at time t [s]: solve time [ms], cumulative failures and adaptations."""
        if not success:
            self._fapa_failures += 1
        if adapted:
            self._fapa_adaptations += 1
        self._fapa_rows.append(
            (float(t), float(solve_ms), float(self._fapa_failures), float(self._fapa_adaptations))
        )
        if len(self._fapa_rows) >= self._capacity:
            self.flush()
        if not success:
            self._sink.at(t)
            self._sink.log(
                "events",
                rr.TextLog(
                    f"FAPA found no adapted plan at t={t:.2f} s ({solve_ms:.1f} ms)", level="WARN"
                ),
            )

    def flush(self) -> None:
        """Send the buffered FAPA series."""
        if not self._fapa_rows:
            return
        rows = np.asarray(self._fapa_rows)
        self._fapa_rows.clear()
        for k, entity in enumerate(("fapa/solve_ms", "fapa/failures", "fapa/adaptations"), 1):
            self._sink.send(entity, rows[:, 0], rr.Scalars.columns(scalars=rows[:, k]))
