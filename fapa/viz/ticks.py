"""The per-tick data of a recording, buffered and sent as columns.

Each recorded tick is copied into a row of a preallocated array and sent with
``send_columns`` every ``capacity`` rows, so a tick costs a few array writes
instead of a dozen ``log`` calls. Entities: ``robot/{com, com_reference,
com_trail, zmp, capture_point, zmp_prediction}``, ``robot/soles/{left,right}``
(support solid, swing outlined), ``robot/contact_forces/{left,right}``,
``plan/moving_box`` and the series ``mpc/solve_ms``, ``mpc/margin/{x,y,z}``,
``tracking/<name>``, ``estimation/<name>``, ``forces/{left,right}``.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from fapa.telemetry import TickRecord
from fapa.viz.bodies import BodyLog
from fapa.viz.sink import RecordingSink, entity_part, yaw_quaternions
from fapa.viz.style import (
    CAPTURE_POINT,
    COM,
    COM_REFERENCE,
    FORCE_SCALE,
    MAX_PREDICTION_POINTS,
    MOVING_BOX,
    SIDES,
    SOLE,
    SOLE_HALF_THICKNESS,
    TRACKING_PALETTE,
    ZMP,
)
from fapa.viz.timing import TimingLog

# Column layout of one recorded tick in the per-tick buffer.
_T = 0
_COM = slice(1, 4)
_ZMP = slice(4, 7)
_CP = slice(7, 10)
_BOX_C = slice(10, 13)
_BOX_S = slice(13, 16)
_BOX_YAW = 16
_MPC_MS = 17
_MARGIN = 18  # 18, 19, 20
_COM_REF = slice(21, 24)
_SOLE = (24, 29)  # per side: x, y, z, yaw, in_contact
_FORCE = (34, 37)  # per side: fx, fy, fz (NaN: no force data this tick)
_FORCE_AT = (40, 43)  # per side: arrow origin x, y, z
_WIDTH = 46


class ComTrail:
    """The CoM trail: a sample every ``every`` recorded ticks; at each sample the trail
    is redrawn over the last ``seconds`` [s] (None: the whole trajectory)."""

    def __init__(self, every: int, seconds: float | None) -> None:
        self.every = every
        self.seconds = seconds
        self._points = np.empty((256, 3))
        self._times = np.empty(256)
        self._n = 0
        self._samples: list[tuple[float, int]] = []

    def sample(self, t: float, com: np.ndarray) -> None:
        """Add the CoM (3,) [m] at time t [s]."""
        if self._n == len(self._points):
            self._points = np.concatenate([self._points, np.empty_like(self._points)])
            self._times = np.concatenate([self._times, np.empty_like(self._times)])
        self._points[self._n] = com
        self._times[self._n] = t
        self._n += 1
        self._samples.append((t, self._n))

    @property
    def pending(self) -> bool:
        """Whether samples were added since the last :meth:`take`."""
        return bool(self._samples)

    def take(self) -> tuple[list[float], list[np.ndarray]]:
        """The time [s] and the strip (k, 3) [m] of each sample since the last call."""
        strips = []
        for t, count in self._samples:
            lo = 0
            if self.seconds is not None:
                lo = int(np.searchsorted(self._times[:count], t - self.seconds))
            strips.append(self._points[lo:count].copy())
        times = [t for t, _ in self._samples]
        self._samples.clear()
        return times, strips


_UNITS = {"com_velocity": "m/s"}
"""The unit of a named series where it is not metres."""


def _fill_row(r: np.ndarray, tick: TickRecord) -> None:
    """The tick's numbers into a buffer row (NaN where the tick has none)."""
    r.fill(np.nan)
    r[_T] = float(tick.t)
    r[_COM] = tick.com
    r[_ZMP] = tick.zmp
    r[_CP] = tick.capture_point
    r[_BOX_C] = tick.box_centre
    r[_BOX_S] = tick.box_size
    r[_BOX_YAW] = tick.box_yaw
    r[_MPC_MS] = tick.mpc_solve_ms
    r[_MARGIN : _MARGIN + 3] = tick.margins
    if tick.com_reference is not None:
        r[_COM_REF] = tick.com_reference
    for s in tick.soles:
        k = _SOLE[s.side == "right"]
        r[k : k + 3] = s.position
        r[k + 3] = s.yaw
        r[k + 4] = 1.0 if s.in_contact else 0.0
    if tick.contact_forces:
        for side_i, side in enumerate(SIDES):
            k = _FORCE[side_i]
            f = tick.contact_forces.get(side)
            r[k : k + 3] = 0.0 if f is None else f
            at = _FORCE_AT[side_i]
            r[at : at + 3] = r[_SOLE[side_i] : _SOLE[side_i] + 3]
        for s in tick.sole_measured:
            at = _FORCE_AT[s.side == "right"]
            r[at : at + 3] = s.position


class TickLog:
    """The buffered ticks of one recording.

    Args:
        sink: where to log.
        timing: the timing lanes (advanced by the ticks, flushed with them).
        bodies: receives the body poses ticks carry.
        half_sole: half length and half width of a sole [m].
        capacity: recorded ticks buffered before they are sent.
        decimate: record every ``decimate``-th tick.
        trail_every: recorded ticks between two CoM trail samples.
        trail_seconds: length of the CoM trail [s]; None: the whole trajectory.
    """

    def __init__(
        self,
        sink: RecordingSink,
        timing: TimingLog,
        bodies: BodyLog,
        half_sole: tuple[float, float],
        *,
        capacity: int,
        decimate: int,
        trail_every: int,
        trail_seconds: float | None,
    ) -> None:
        self._sink = sink
        self._timing = timing
        self._bodies = bodies
        self._decimate = decimate
        self._rows = np.full((capacity, _WIDTH), np.nan)
        self._n = 0
        self._calls = 0
        self._recorded = 0
        self._pred: list[np.ndarray | None] = []
        # per prefix (tracking, estimation): name → buffered (t, value)
        self._series: dict[str, dict[str, list[tuple[float, float]]]] = {
            "tracking": {},
            "estimation": {},
        }
        self._trail = ComTrail(trail_every, trail_seconds)
        self._log_styles(half_sole)

    def _log_styles(self, half_sole: tuple[float, float]) -> None:
        """Static styles of everything sent per tick (the rows carry only data)."""
        s = self._sink
        s.static("robot/com", rr.Points3D.from_fields(radii=0.03, colors=COM))
        s.static("robot/com_reference", rr.Points3D.from_fields(radii=0.015, colors=COM_REFERENCE))
        s.static("robot/com_trail", rr.LineStrips3D.from_fields(radii=0.004, colors=COM))
        s.static("robot/zmp", rr.Points3D.from_fields(radii=0.02, colors=ZMP))
        s.static("robot/capture_point", rr.Points3D.from_fields(radii=0.02, colors=CAPTURE_POINT))
        s.static("robot/zmp_prediction", rr.LineStrips3D.from_fields(radii=0.005, colors=ZMP))
        s.static(
            "plan/moving_box",
            rr.Boxes3D.from_fields(colors=MOVING_BOX, fill_mode="majorwireframe", radii=0.003),
        )
        hl, hw = half_sole
        for side in SIDES:
            s.static(
                f"robot/soles/{side}",
                rr.Boxes3D.from_fields(
                    half_sizes=[hl, hw, SOLE_HALF_THICKNESS], colors=SOLE[side], radii=0.003
                ),
            )
            s.static(
                f"robot/contact_forces/{side}",
                rr.Arrows3D.from_fields(colors=SOLE[side], radii=0.008),
            )
        s.series("mpc/solve_ms", "IS-MPC solve [ms]", (230, 230, 230, 255))
        for axis, color in zip(
            "xyz", ((230, 80, 80, 255), (80, 200, 80, 255), (90, 140, 255, 255)), strict=True
        ):
            s.series(f"mpc/margin/{axis}", f"margin {axis}", color)
        for side in SIDES:
            s.series(f"forces/{side}", f"{side} fz", SOLE[side])

    def log(self, tick: TickRecord) -> None:
        """One control tick (buffered; every ``decimate``-th is recorded)."""
        self._calls += 1
        if (self._calls - 1) % self._decimate:
            return
        t = float(tick.t)
        _fill_row(self._rows[self._n], tick)
        zp = tick.zmp_prediction
        if zp is not None and len(zp):
            stride = -(-len(zp) // MAX_PREDICTION_POINTS)
            self._pred.append(np.array(zp[::stride], dtype=np.float32))
        else:
            self._pred.append(None)
        self._add_series("tracking", tick.tracking_error, t)
        self._add_series("estimation", tick.estimation_error, t)
        if self._recorded % self._trail.every == 0:
            self._trail.sample(t, tick.com)
        if t >= self._timing.next_change_t - 1e-9:
            self._timing.advance(t)
        self._recorded += 1
        self._n += 1
        if tick.body_positions is not None and tick.body_quaternions is not None:
            self._bodies.log_tick_poses(t, tick.body_positions, tick.body_quaternions)
        if self._n == len(self._rows):
            self.flush()

    def _add_series(self, prefix: str, values: dict[str, float], t: float) -> None:
        """Buffer the named values of a tick, styling each series the first time."""
        group = self._series[prefix]
        for name, value in values.items():
            series = group.get(name)
            if series is None:
                color = TRACKING_PALETTE[len(group) % len(TRACKING_PALETTE)]
                series = group[name] = []
                unit = _UNITS.get(name, "m")
                self._sink.series(f"{prefix}/{entity_part(name)}", f"{name} [{unit}]", color)
            series.append((t, float(value)))

    def flush(self) -> None:
        """Send the buffered ticks (and the timing changes they passed)."""
        n = self._n
        if n == 0 and not self._timing.pending:
            return
        rows = self._rows[:n]
        if n:
            self._flush_points(rows)
            for side_i, side in enumerate(SIDES):
                self._flush_sole(rows, side_i, side)
                self._flush_forces(rows, side_i, side)
            send = self._sink.send
            send("mpc/solve_ms", rows[:, _T], rr.Scalars.columns(scalars=rows[:, _MPC_MS]))
            for a, axis in enumerate("xyz"):
                send(
                    f"mpc/margin/{axis}",
                    rows[:, _T],
                    rr.Scalars.columns(scalars=rows[:, _MARGIN + a]),
                )
        for prefix, group in self._series.items():
            for name, series in group.items():
                if series:
                    arr = np.asarray(series)
                    self._sink.send(
                        f"{prefix}/{entity_part(name)}",
                        arr[:, 0],
                        rr.Scalars.columns(scalars=arr[:, 1]),
                    )
                    series.clear()
        if self._trail.pending:
            self._flush_trail()
        self._timing.flush()
        self._n = 0
        self._pred.clear()

    def _flush_points(self, rows: np.ndarray) -> None:
        send, times = self._sink.send, rows[:, _T]
        send("robot/com", times, rr.Points3D.columns(positions=rows[:, _COM]))
        send("robot/zmp", times, rr.Points3D.columns(positions=rows[:, _ZMP]))
        send("robot/capture_point", times, rr.Points3D.columns(positions=rows[:, _CP]))
        ref = ~np.isnan(rows[:, _COM_REF.start])
        if ref.any():
            send(
                "robot/com_reference",
                times[ref],
                rr.Points3D.columns(positions=rows[ref, _COM_REF]),
            )
        send(
            "plan/moving_box",
            times,
            rr.Boxes3D.columns(
                centers=rows[:, _BOX_C],
                half_sizes=0.5 * rows[:, _BOX_S],
                quaternions=yaw_quaternions(rows[:, _BOX_YAW]),
            ),
        )
        pred = [p for p in self._pred if p is not None]
        if pred:
            has = np.array([p is not None for p in self._pred])
            # Equal lengths (the usual case) go as one (rows, K, 3) array: rerun's fast path.
            strips = np.stack(pred) if len({len(p) for p in pred}) == 1 else pred
            send("robot/zmp_prediction", times[has], rr.LineStrips3D.columns(strips=strips))

    def _flush_sole(self, rows: np.ndarray, side_i: int, side: str) -> None:
        k = _SOLE[side_i]
        m = ~np.isnan(rows[:, k])
        if m.any():
            centers = rows[m, k : k + 3].copy()
            centers[:, 2] += SOLE_HALF_THICKNESS
            fill = np.where(rows[m, k + 4] > 0.5, "solid", "majorwireframe").tolist()
            self._sink.send(
                f"robot/soles/{side}",
                rows[m, _T],
                rr.Boxes3D.columns(
                    centers=centers, quaternions=yaw_quaternions(rows[m, k + 3]), fill_mode=fill
                ),
            )

    def _flush_forces(self, rows: np.ndarray, side_i: int, side: str) -> None:
        k, at = _FORCE[side_i], _FORCE_AT[side_i]
        m = ~np.isnan(rows[:, k])
        if not m.any():
            return
        times = rows[m, _T]
        f = rows[m, k : k + 3]
        self._sink.send(f"forces/{side}", times, rr.Scalars.columns(scalars=f[:, 2]))
        origins = rows[m, at : at + 3]
        origins = np.where(np.isnan(origins), 0.0, origins)
        shown = np.linalg.norm(f, axis=1) > 1e-6
        if shown.any():
            cols = rr.Arrows3D.columns(vectors=FORCE_SCALE * f[shown], origins=origins[shown])
            cols = cols.partition(shown.astype(np.int32))
        else:
            cols = rr.Arrows3D.columns(vectors=np.zeros((0, 3)), origins=np.zeros((0, 3)))
            cols = cols.partition(np.zeros(int(m.sum()), dtype=np.int32))
        self._sink.send(f"robot/contact_forces/{side}", times, cols)

    def _flush_trail(self) -> None:
        times, strips = self._trail.take()
        self._sink.send("robot/com_trail", times, rr.LineStrips3D.columns(strips=strips))
        self._timing.log_cursor(times)
