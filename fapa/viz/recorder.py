"""A run as a rerun recording (``.rrd``): terrain, plans, the robot and the controller's numbers.

Entity tree (world frame, z up, SI units; one timeline ``sim_time`` [s]):
``world/*`` the terrain (:mod:`fapa.viz.terrain`), ``plan/*`` the footstep
plans (:mod:`fapa.viz.plans`), ``robot/*`` and the series ``mpc/*``,
``tracking/*``, ``estimation/*``, ``forces/*`` per tick (:mod:`fapa.viz.ticks`),
``robot/body/<name>`` body meshes and poses (:mod:`fapa.viz.bodies`),
``timing/*`` phase lanes and bands (:mod:`fapa.viz.timing`), ``robot/push``,
``fapa/*`` and ``events`` (:mod:`fapa.viz.events`). The file is written under
a temporary name and renamed to ``path`` only when the recording closes
successfully: ``path`` is complete or absent.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr

from fapa.atomic import KeptIfComplete
from fapa.errors import InputError
from fapa.plan import Plan
from fapa.sim.push import Push
from fapa.telemetry import TickRecord
from fapa.viz import BodyMesh
from fapa.viz.blueprint import run_blueprint
from fapa.viz.bodies import BodyLog
from fapa.viz.events import EventLog
from fapa.viz.plans import PlanLog
from fapa.viz.sink import TIMELINE, RecordingSink
from fapa.viz.terrain import log_world
from fapa.viz.ticks import TickLog
from fapa.viz.timing import TimingLog, phase_changes
from fapa.world import World

__all__ = ["TIMELINE", "BodyMesh", "RunRecorder", "phase_changes"]


def _check(
    foot_length: float,
    foot_width: float,
    decimate: int,
    flush_every: int,
    trail_every: int,
    trail_seconds: float | None,
) -> None:
    if not (foot_length > 0.0 and foot_width > 0.0):
        raise InputError(
            f"foot_length and foot_width must be positive, got {foot_length}, {foot_width}"
        )
    for name, value in (
        ("decimate", decimate),
        ("flush_every", flush_every),
        ("trail_every", trail_every),
    ):
        if int(value) != value or value < 1:
            raise InputError(f"{name} must be a positive integer, got {value!r}")
    if trail_seconds is not None and not trail_seconds > 0.0:
        raise InputError(f"trail_seconds must be positive or None, got {trail_seconds}")


class RunRecorder(KeptIfComplete):
    """Writes one run to a ``.rrd`` file, cheaply enough to be called at 100 Hz.

    Args:
        path: the recording to write; it appears only when :meth:`close` succeeds.
            None: no file (with ``connect``).
        connect: also stream live to the rerun viewer or server at this gRPC URL.
        application_id: rerun application id (blueprints are kept per id).
        foot_length: sole length [m].
        foot_width: sole width [m].
        decimate: record every ``decimate``-th call of :meth:`log_tick` and of
            :meth:`log_body_poses` (1: all).
        flush_every: recorded ticks (and body-pose frames) buffered before they
            are sent to the file.
        trail_every: recorded ticks between two CoM trail samples (the trail is
            redrawn at each sample).
        trail_seconds: length of the CoM trail [s]; None: the whole trajectory.

    Attributes:
        path: the recording.
        part: the temporary file written until :meth:`close`.

    Usable as a context manager: leaving it with an exception closes it with
    ``ok=False`` (no file is left at ``path``).
    """

    def __init__(
        self,
        path: Path | None,
        *,
        connect: str | None = None,
        application_id: str = "fapa",
        foot_length: float,
        foot_width: float,
        decimate: int = 1,
        flush_every: int = 500,
        trail_every: int = 10,
        trail_seconds: float | None = None,
    ) -> None:
        _check(foot_length, foot_width, decimate, flush_every, trail_every, trail_seconds)
        half_sole = (0.5 * float(foot_length), 0.5 * float(foot_width))
        self._decimate = int(decimate)
        self._pose_calls = 0
        self._closed = False
        self._result: Path | None = None
        self._sink = RecordingSink(None if path is None else Path(path), application_id, connect)
        self.path = self._sink.path
        self.part = self._sink.part
        # Active, not only default: a recording opens with this layout even when
        # the viewer remembers another one for the application id.
        self._sink.rec.send_blueprint(run_blueprint(), make_active=True, make_default=True)
        self._sink.rec.send_recording_name(self.path.stem if self.path is not None else "fapa run")
        self._sink.static("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
        self._timing = TimingLog(self._sink)
        self._plans = PlanLog(self._sink, self._timing, half_sole)
        self._bodies = BodyLog(self._sink, int(flush_every))
        self._ticks = TickLog(
            self._sink,
            self._timing,
            self._bodies,
            half_sole,
            capacity=int(flush_every),
            decimate=self._decimate,
            trail_every=int(trail_every),
            trail_seconds=trail_seconds,
        )
        self._events = EventLog(self._sink)

    # ------------------------------------------------------------------ static scene

    def log_world(self, world: World) -> None:
        """Terrain blocks (translucent boxes) and patches (filled, outlined, labelled), static."""
        log_world(self._sink, world)

    def log_candidate_plan(self, plan: Plan) -> None:
        """The candidate footsteps in green (static) and its timing lane ``timing/nominal``.

        The candidate is also the current plan until :meth:`log_plan` says otherwise.
        """
        self._plans.log_candidate(plan)

    def log_robot_meshes(self, meshes: Sequence[BodyMesh]) -> None:
        """One static mesh per body at ``robot/body/<name>``, vertices in the body frame.

        The order of ``meshes`` is the body order of :attr:`TickRecord.body_positions`
        when ticks carry body poses.
        """
        self._bodies.log_meshes(meshes)

    # ------------------------------------------------------------------ over time

    def log_replan(self, t: float, plan: Plan, first: int) -> None:
        """The candidate replanned at time t [s] from footstep ``first`` on, in blue."""
        self._plans.log_replanned(t, plan, first)

    def log_plan(self, t: float, plan: Plan, executed: int, adapted: range | None = None) -> None:
        """The plan at time t [s]: executed footsteps grey, the adapted subplan red, the timing.

        Args:
            t: time [s].
            plan: the current plan (after every override).
            executed: footsteps ``[0, executed)`` have been taken.
            adapted: indices into ``plan.steps`` of the current adapted subplan; None
                clears it.
        """
        self._plans.log(t, plan, executed, adapted)

    def log_timing(self, t: float, nominal: Plan, current: Plan) -> None:
        """The timing of the nominal and current plans at time t [s].

        ``timing/bands/{nominal,adapted}`` show both plans' phases as bands over
        time, as they stand at t. The lane ``timing/adapted`` follows the
        current plan: each phase change is recorded when a tick passes it, so
        after the run the lane shows the timing as executed.
        """
        self._timing.log(t, nominal, current)

    def log_tick(self, tick: TickRecord) -> None:
        """One control tick (buffered; sent every ``flush_every`` recorded ticks).

        Body poses carried by the tick are recorded too when :meth:`log_robot_meshes`
        named as many bodies (do not also pass them to :meth:`log_body_poses`).
        """
        self._ticks.log(tick)

    def log_body_poses(
        self,
        t: float,
        names: Sequence[str],
        positions: np.ndarray,
        quaternions_xyzw: np.ndarray,
    ) -> None:
        """Body poses at time t [s] (buffered; sent as one column per body every ``flush_every``).

        Args:
            t: time [s].
            names: body names (B), as given to :meth:`log_robot_meshes`.
            positions: (B, 3) body positions [m] (world), copied.
            quaternions_xyzw: (B, 4) body orientations, xyzw, copied.
        """
        self._pose_calls += 1
        if (self._pose_calls - 1) % self._decimate:
            return
        self._bodies.add(float(t), names, positions, quaternions_xyzw)

    def log_push(self, t: float, push: Push, point: np.ndarray, force: float | None = None) -> None:
        """A push: an arrow ending at ``point`` (the CoM) while it acts, and an event.

        May be called on every tick the push acts; the arrow then follows the point.

        Args:
            t: time [s].
            push: the push (its direction, magnitude [m/s²] and duration [s]); the
                arrow is shown at least :data:`fapa.viz.style.PUSH_SHOW_MIN`.
            point: (3,) where the arrow ends [m] (the CoM).
            force: the push as a force [N], if the plant applies one.
        """
        self._events.log_push(t, push, point, force)

    def log_fapa(self, t: float, solve_ms: float, success: bool, adapted: bool) -> None:
        """One FAPA solve at time t [s]: solve time [ms], cumulative failures and adaptations."""
        self._events.log_fapa(t, solve_ms, success, adapted)

    # ------------------------------------------------------------------ closing

    def flush(self) -> None:
        """Send every buffered tick and body pose to the file."""
        self._ticks.flush()
        self._bodies.flush()
        self._events.flush()
        self._sink.rec.flush()

    def close(self, ok: bool = True) -> Path | None:
        """Finish the recording.

        Args:
            ok: keep it: the temporary file is renamed to ``path``. Otherwise
                it is deleted.

        Returns:
            ``path`` when kept, else None. Closing twice returns the first result.
        """
        if self._closed:
            return self._result
        self._closed = True
        try:
            if ok:
                self._ticks.flush()
                self._bodies.flush()
                self._events.flush()
        except BaseException:
            self._sink.close(ok=False)
            raise
        self._result = self._sink.close(ok)
        return self._result

    def __enter__(self) -> RunRecorder:
        return self
