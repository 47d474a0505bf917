"""A run as a rerun recording (``.rrd``): terrain, plans, the robot and the controller's numbers.

Entity tree (world frame, z up, SI units; one timeline ``sim_time`` [s]):

* ``world/blocks`` — terrain blocks, translucent (static);
  ``world/patches/<i>/{surface,outline,label}`` — the reduced convex patches at
  their height, labelled with their index (static).
* ``plan/candidate`` — the candidate footsteps, green (static);
  ``plan/executed`` — footsteps already taken, grey; ``plan/adapted`` — the
  current adapted subplan, red; ``plan/moving_box`` — the IS-MPC moving box.
* ``robot/com``, ``robot/com_reference``, ``robot/com_trail``, ``robot/zmp``,
  ``robot/capture_point``, ``robot/zmp_prediction``;
  ``robot/soles/{left,right}`` — sole references (support solid, swing
  outlined); ``robot/contact_forces/{left,right}`` — measured contact forces;
  ``robot/push`` — a push while it acts; ``robot/body/<name>`` — body meshes.
* ``mpc/solve_ms``, ``mpc/margin/{x,y,z}``, ``fapa/{solve_ms,failures,adaptations}``,
  ``tracking/<name>``, ``forces/{left,right}`` — time series.
* ``timing/nominal``, ``timing/adapted`` — phase lanes (standing grey, double
  support green, single support blue) of the candidate plan and of the plan as
  executed; ``timing/bands/*`` — the nominal and current plan's phases as
  bands over time, with a cursor at the current time; ``events`` — pushes and
  FAPA failures.

Per-tick data is copied into preallocated arrays and sent with
``send_columns`` every ``flush_every`` recorded ticks (and at :meth:`close`),
so a tick costs a few array writes instead of a dozen ``log`` calls. The file
is written to ``<path>.part`` and renamed to ``path`` only when the recording
closes successfully: ``path`` is complete or absent.
"""

from __future__ import annotations

import logging
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

import numpy as np
import rerun as rr

from fapa.errors import InputError
from fapa.plan import Footstep, Plan
from fapa.telemetry import TickRecord
from fapa.viz import BodyMesh
from fapa.viz.blueprint import run_blueprint
from fapa.world import World

__all__ = ["TIMELINE", "BodyMesh", "RunRecorder"]

log = logging.getLogger(__name__)

TIMELINE = "sim_time"
"""Name of the simulation-time timeline [s]."""

Rgba = tuple[int, int, int, int]

CANDIDATE: Rgba = (60, 180, 75, 170)
EXECUTED: Rgba = (150, 150, 150, 235)
ADAPTED: Rgba = (230, 40, 40, 255)
DOUBLE_SUPPORT: Rgba = (60, 180, 75, 255)
SINGLE_SUPPORT: Rgba = (50, 110, 230, 255)
STANDING: Rgba = (120, 120, 120, 255)
BLOCK: Rgba = (170, 150, 125, 70)
PATCH_PALETTE: tuple[Rgba, ...] = (
    (230, 200, 120, 150),
    (225, 150, 85, 150),
    (180, 140, 215, 150),
    (95, 195, 195, 150),
    (215, 125, 165, 150),
)
COM: Rgba = (255, 255, 255, 255)
COM_REFERENCE: Rgba = (255, 220, 120, 255)
ZMP: Rgba = (255, 60, 200, 255)
CAPTURE_POINT: Rgba = (0, 220, 255, 255)
MOVING_BOX: Rgba = (255, 200, 0, 255)
SOLE: dict[str, Rgba] = {"left": (120, 180, 255, 220), "right": (255, 160, 80, 220)}
PUSH: Rgba = (255, 80, 30, 255)
TRACKING_PALETTE: tuple[Rgba, ...] = (
    (255, 220, 120, 255),
    (120, 220, 255, 255),
    (255, 130, 200, 255),
    (170, 255, 140, 255),
    (200, 170, 255, 255),
)

FOOTSTEP_HALF_THICKNESS = 0.002
"""Half thickness of a drawn footstep [m]."""
PLAN_LIFT = {"candidate": 0.003, "executed": 0.006, "adapted": 0.009}
"""Height of each kind of footstep above its sole height, so that they stack [m]."""
SOLE_HALF_THICKNESS = 0.005
"""Half thickness of a drawn sole reference [m]."""
PATCH_LIFT = 0.002
"""Height of a drawn patch above its block's top [m]."""
MAX_PREDICTION_POINTS = 20
"""The ZMP prediction is drawn with at most this many points."""
FORCE_SCALE = 5e-4
"""Length of a contact-force arrow per newton [m/N]."""
PUSH_SCALE = 0.03
"""Length of a push arrow per m/s² of push acceleration [m/(m/s²)]."""
PUSH_SHOW_MIN = 0.3
"""A push arrow stays visible at least this long, however short the push [s]."""
BAND_LINES = 12
"""Horizontal lines that fill one timing band."""
SIDES = ("left", "right")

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

_SAFE = re.compile(r"[^A-Za-z0-9_\-]")


def _entity_part(name: str) -> str:
    """A name as one entity path part (characters outside [A-Za-z0-9_-] become '_')."""
    return _SAFE.sub("_", name) or "_"


def _yaw_quaternions(yaw: np.ndarray) -> np.ndarray:
    """(N, 4) xyzw quaternions of rotations by yaw [rad] about z."""
    half = 0.5 * np.asarray(yaw, dtype=float).reshape(-1)
    q = np.zeros((half.size, 4))
    q[:, 2] = np.sin(half)
    q[:, 3] = np.cos(half)
    return q


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (V, 3) of a triangle mesh."""
    v = vertices.astype(np.float64)
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return n.astype(np.float32)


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


_STATE_COLOR = {"stand": STANDING, "ds": DOUBLE_SUPPORT, "ss": SINGLE_SUPPORT}


class RunRecorder:
    """Writes one run to a ``.rrd`` file, cheaply enough to be called at 100 Hz.

    Args:
        path: the recording to write; it appears only when :meth:`close` succeeds.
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

    Usable as a context manager: leaving it with an exception closes it with
    ``ok=False`` (no file is left at ``path``).
    """

    def __init__(
        self,
        path: Path,
        *,
        application_id: str = "fapa",
        foot_length: float,
        foot_width: float,
        decimate: int = 1,
        flush_every: int = 500,
        trail_every: int = 10,
        trail_seconds: float | None = None,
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
        self.path = Path(path)
        self.part = self.path.with_name(self.path.name + ".part")
        self._half_sole = (0.5 * float(foot_length), 0.5 * float(foot_width))
        self._decimate = int(decimate)
        self._cap = int(flush_every)
        self._trail_every = int(trail_every)
        self._trail_seconds = trail_seconds
        self._closed = False
        self._result: Path | None = None

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._rec = rr.RecordingStream(application_id)
        self._rec.set_log_tick_enabled(False)
        self._rec.set_log_time_enabled(False)
        self._rec.save(self.part)
        # Active, not only default: a recording opens with this layout even when
        # the viewer remembers another one for the application id.
        self._rec.send_blueprint(run_blueprint(), make_active=True, make_default=True)
        self._rec.send_recording_name(self.path.stem)

        # Per-tick buffer.
        self._rows = np.full((self._cap, _WIDTH), np.nan)
        self._n = 0
        self._tick_calls = 0
        self._recorded = 0
        self._pred: list[np.ndarray | None] = []
        self._track: dict[str, list[tuple[float, float]]] = {}
        self._trail = np.empty((256, 3))
        self._trail_t = np.empty(256)
        self._trail_n = 0
        self._trail_rows: list[tuple[float, int]] = []
        self._state_rows: list[tuple[float, str]] = []
        # Body poses buffer.
        self._mesh_names: tuple[str, ...] = ()
        self._body_paths: dict[str, str] = {}
        self._pose_names: tuple[str, ...] = ()
        self._pose_t = np.empty(self._cap)
        self._pose_p = np.empty((0, self._cap, 3))
        self._pose_q = np.empty((0, self._cap, 4))
        self._pose_n = 0
        self._pose_calls = 0
        self._pose_mismatch_warned = False
        # Plans and timing.
        self._candidate: Plan | None = None
        # What was last drawn (the objects themselves: an id() can be reused).
        self._drawn_plan: tuple[Plan, int, tuple[int, int] | None] | None = None
        self._adapted_shown = False
        self._timing_plans: tuple[Plan, Plan] | None = None
        self._nominal_bands: Plan | None = None
        self._banded_changes = np.zeros(0)
        self._band_h = 0.0
        self._changes: tuple[np.ndarray, tuple[str, ...]] = (np.zeros(0), ())
        self._next_change = 0
        self._next_change_t = math.inf
        self._state = ""
        # Pushes and FAPA.
        self._push_key: tuple[float, float, tuple[float, ...]] | None = None
        self._push_clear_t = -math.inf
        self._fapa_failures = 0
        self._fapa_adaptations = 0

        self._log_styles()

    # ------------------------------------------------------------------ helpers

    def _at(self, t: float) -> None:
        self._rec.set_time(TIMELINE, duration=float(t))

    def _static(self, entity: str, *archetypes: rr.AsComponents) -> None:
        self._rec.log(entity, *archetypes, static=True)

    def _series(self, entity: str, name: str, color: Rgba, width: float = 1.5) -> None:
        self._static(entity, rr.SeriesLines(names=name, colors=color, widths=width))

    def _log_styles(self) -> None:
        """Static styles of everything sent per tick (the per-tick rows carry only data)."""
        hl, hw = self._half_sole
        self._static("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
        self._static("robot/com", rr.Points3D.from_fields(radii=0.03, colors=COM))
        self._static(
            "robot/com_reference", rr.Points3D.from_fields(radii=0.015, colors=COM_REFERENCE)
        )
        self._static("robot/com_trail", rr.LineStrips3D.from_fields(radii=0.004, colors=COM))
        self._static("robot/zmp", rr.Points3D.from_fields(radii=0.02, colors=ZMP))
        self._static(
            "robot/capture_point", rr.Points3D.from_fields(radii=0.02, colors=CAPTURE_POINT)
        )
        self._static("robot/zmp_prediction", rr.LineStrips3D.from_fields(radii=0.005, colors=ZMP))
        self._static(
            "plan/moving_box",
            rr.Boxes3D.from_fields(colors=MOVING_BOX, fill_mode="majorwireframe", radii=0.003),
        )
        for side in SIDES:
            self._static(
                f"robot/soles/{side}",
                rr.Boxes3D.from_fields(
                    half_sizes=[hl, hw, SOLE_HALF_THICKNESS], colors=SOLE[side], radii=0.003
                ),
            )
            self._static(
                f"robot/contact_forces/{side}",
                rr.Arrows3D.from_fields(colors=SOLE[side], radii=0.008),
            )
        self._series("mpc/solve_ms", "IS-MPC solve [ms]", (230, 230, 230, 255))
        for axis, color in zip(
            "xyz", ((230, 80, 80, 255), (80, 200, 80, 255), (90, 140, 255, 255)), strict=True
        ):
            self._series(f"mpc/margin/{axis}", f"margin {axis}", color)
        self._series("fapa/solve_ms", "FAPA solve [ms]", (255, 170, 60, 255))
        self._series("fapa/failures", "FAPA failures", ADAPTED)
        self._series("fapa/adaptations", "plan adaptations", (255, 170, 60, 255))
        for side in SIDES:
            self._series(f"forces/{side}", f"{side} fz", SOLE[side])
        for lane in ("timing/nominal", "timing/adapted"):
            self._static(
                lane,
                rr.StateConfiguration(
                    values=list(_STATE_COLOR),
                    labels=["standing", "double support", "single support"],
                    colors=list(_STATE_COLOR.values()),
                ),
            )
        self._static(
            "timing/bands/now",
            rr.LineStrips2D.from_fields(
                radii=rr.Radius.ui_points(1.5), colors=(255, 255, 255, 255), draw_order=10.0
            ),
        )

    def _footsteps(
        self, steps: Sequence[Footstep], kind: str, color: Rgba, first: int = 0
    ) -> rr.Boxes3D:
        """Footsteps as thin sole-sized boxes, rotated by their yaw."""
        arr = np.array([(f.x, f.y, f.z, f.theta) for f in steps], dtype=float).reshape(-1, 4)
        hl, hw = self._half_sole
        centers = arr[:, :3].copy()
        centers[:, 2] += PLAN_LIFT[kind]
        return rr.Boxes3D(
            centers=centers,
            half_sizes=np.tile([hl, hw, FOOTSTEP_HALF_THICKNESS], (len(arr), 1)),
            quaternions=_yaw_quaternions(arr[:, 3]),
            colors=color,
            fill_mode="solid",
            labels=[f"footstep {first + k}" for k in range(len(arr))],
            show_labels=False,
        )

    # ------------------------------------------------------------------ static scene

    def log_world(self, world: World) -> None:
        """Terrain blocks (translucent boxes) and patches (filled, outlined, labelled), static."""
        if world.blocks:
            bottom = min(0.0, min(float(b.z) for b in world.blocks)) - 0.05
            centers = [(b.x, b.y, 0.5 * (b.z + bottom)) for b in world.blocks]
            half = [(0.5 * b.lx, 0.5 * b.ly, max(0.5 * (b.z - bottom), 1e-3)) for b in world.blocks]
            self._static(
                "world/blocks",
                rr.Boxes3D(
                    centers=centers,
                    half_sizes=half,
                    quaternions=_yaw_quaternions(np.array([b.yaw for b in world.blocks])),
                    colors=BLOCK,
                    fill_mode="transparentfillmajorwireframe",
                    radii=0.002,
                    labels=[f"block {i} (z={b.z:.3f} m)" for i, b in enumerate(world.blocks)],
                    show_labels=False,
                ),
            )
        levels = sorted({round(float(p.z), 6) for p in world.patches})
        for patch in world.patches:
            color = PATCH_PALETTE[levels.index(round(float(patch.z), 6)) % len(PATCH_PALETTE)]
            z = float(patch.z) + PATCH_LIFT
            v = np.column_stack([patch.vertices, np.full(len(patch.vertices), z)])
            fan = np.array([(0, k, k + 1) for k in range(1, len(v) - 1)], dtype=np.uint32)
            base = f"world/patches/{patch.index}"
            self._static(
                f"{base}/surface",
                rr.Mesh3D(
                    vertex_positions=v,
                    triangle_indices=fan,
                    vertex_normals=np.tile([0.0, 0.0, 1.0], (len(v), 1)),
                    albedo_factor=color,
                ),
            )
            self._static(
                f"{base}/outline",
                rr.LineStrips3D([np.vstack([v, v[:1]])], radii=0.004, colors=(*color[:3], 255)),
            )
            c = patch.centroid
            self._static(
                f"{base}/label",
                rr.Points3D(
                    [(c[0], c[1], z)],
                    radii=0.004,
                    colors=(255, 255, 255, 255),
                    labels=[f"{patch.index}"],
                    show_labels=True,
                ),
            )

    def log_candidate_plan(self, plan: Plan) -> None:
        """The candidate footsteps in green (static) and its timing lane ``timing/nominal``.

        The candidate is also the current plan until :meth:`log_plan` says otherwise.
        """
        self._candidate = plan
        self._static("plan/candidate", self._footsteps(plan.steps, "candidate", CANDIDATE))
        times, states = phase_changes(plan)
        self._rec.send_columns(
            "timing/nominal",
            indexes=[rr.TimeColumn(TIMELINE, duration=times)],
            columns=rr.StateChange.columns(state=list(states)),
        )
        self.log_timing(0.0, plan, plan)

    def log_robot_meshes(self, meshes: Sequence[BodyMesh]) -> None:
        """One static mesh per body at ``robot/body/<name>``, vertices in the body frame.

        The order of ``meshes`` is the body order of :attr:`TickRecord.body_positions`
        when ticks carry body poses.
        """
        names = [m.name for m in meshes]
        if len(set(names)) != len(names):
            raise InputError(f"body mesh names must be unique, got {names}")
        for m in meshes:
            path = self._body_path(m.name)
            rgba = tuple(round(255 * c) for c in m.color)
            self._static(
                path,
                rr.Mesh3D(
                    vertex_positions=m.vertices,
                    triangle_indices=m.faces.astype(np.uint32),
                    vertex_normals=_vertex_normals(m.vertices, m.faces),
                    albedo_factor=rgba,
                ),
            )
        self._mesh_names = tuple(names)

    def _body_path(self, name: str) -> str:
        path = self._body_paths.get(name)
        if path is None:
            path = f"robot/body/{_entity_part(name)}"
            if path in self._body_paths.values():
                raise InputError(f"body name {name!r} collides with another once made a path")
            self._body_paths[name] = path
        return path

    # ------------------------------------------------------------------ plans and timing

    def log_plan(self, t: float, plan: Plan, executed: int, adapted: range | None = None) -> None:
        """The plan at time t [s]: executed footsteps grey, the adapted subplan red, the timing.

        Args:
            t: time [s].
            plan: the current plan (after every override).
            executed: footsteps ``[0, executed)`` have been taken.
            adapted: indices into ``plan.steps`` of the current adapted subplan; None
                clears it.
        """
        n = len(plan.steps)
        if not 0 <= executed <= n:
            raise InputError(f"executed={executed} outside 0..{n}")
        if adapted is not None and len(adapted) and (adapted.start < 0 or adapted[-1] >= n):
            raise InputError(f"adapted footsteps {adapted} outside 0..{n - 1}")
        span = None if adapted is None else (adapted.start, adapted.stop)
        drawn = self._drawn_plan
        if drawn is None or drawn[0] is not plan or drawn[1:] != (int(executed), span):
            self._drawn_plan = (plan, int(executed), span)
            self._at(t)
            if executed > 0:
                self._rec.log(
                    "plan/executed", self._footsteps(plan.steps[:executed], "executed", EXECUTED)
                )
            else:
                self._rec.log("plan/executed", rr.Clear(recursive=False))
            if adapted is not None and len(adapted):
                steps = [plan.steps[j] for j in adapted]
                self._rec.log(
                    "plan/adapted", self._footsteps(steps, "adapted", ADAPTED, adapted.start)
                )
                self._adapted_shown = True
            elif self._adapted_shown:
                self._rec.log("plan/adapted", rr.Clear(recursive=False))
                self._adapted_shown = False
        self.log_timing(t, self._candidate if self._candidate is not None else plan, plan)

    def log_timing(self, t: float, nominal: Plan, current: Plan) -> None:
        """The timing of the nominal and current plans at time t [s].

        ``timing/bands/{nominal,adapted}`` show both plans' phases as bands over
        time (standing grey, double support green, single support blue), as
        they stand at t. The lane ``timing/adapted`` follows the current plan:
        each phase change is recorded when a tick passes it, so after the run
        the lane shows the timing as executed.
        """
        last = self._timing_plans
        if last is not None and last[0] is nominal and last[1] is current:
            return
        self._timing_plans = (nominal, current)
        self._set_current_timing(t, current)
        changes = self._changes[0]
        if self._band_h == 0.0:
            self._band_h = max(nominal.duration, 1.0) / 25.0
            h = self._band_h
            self._static(
                "timing/bands/labels",
                rr.Points2D(
                    [(-1.5 * h, 0.5 * h), (-1.5 * h, 1.9 * h)],
                    radii=rr.Radius.ui_points(0.5),
                    labels=["nominal", "adapted"],
                    show_labels=True,
                    colors=(220, 220, 220, 255),
                ),
            )
        self._at(t)
        if nominal is not self._nominal_bands:
            self._nominal_bands = nominal
            self._rec.log("timing/bands/nominal", self._bands(nominal, 0.0))
        # A new plan object with the same timing (a position-only adaptation) draws nothing new.
        if not np.array_equal(changes, self._banded_changes):
            self._banded_changes = changes
            self._rec.log("timing/bands/adapted", self._bands(current, 1.4 * self._band_h))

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
        colors = np.repeat(np.array([_STATE_COLOR[states[i]] for i in keep]), BAND_LINES, axis=0)
        return rr.LineStrips2D(strips, radii=r, colors=colors, draw_order=1.0)

    def _set_current_timing(self, t: float, plan: Plan) -> None:
        times, states = phase_changes(plan)
        i = int(np.searchsorted(times, t + 1e-9, side="right"))
        now = states[i - 1] if i > 0 else ""
        if now != self._state:
            self._state = now
            self._state_rows.append((float(t), now))
        self._changes = (times, states)
        self._next_change = i
        self._next_change_t = float(times[i]) if i < len(times) else math.inf

    def _advance_timing(self, t: float) -> None:
        times, states = self._changes
        i = self._next_change
        while i < len(times) and times[i] <= t + 1e-9:
            if states[i] != self._state:
                self._state = states[i]
                self._state_rows.append((float(times[i]), states[i]))
            i += 1
        self._next_change = i
        self._next_change_t = float(times[i]) if i < len(times) else math.inf

    # ------------------------------------------------------------------ per tick

    def log_tick(self, tick: TickRecord) -> None:
        """One control tick (buffered; sent every ``flush_every`` recorded ticks).

        Body poses carried by the tick are recorded too when :meth:`log_robot_meshes`
        named as many bodies (do not also pass them to :meth:`log_body_poses`).
        """
        self._tick_calls += 1
        if (self._tick_calls - 1) % self._decimate:
            return
        t = float(tick.t)
        r = self._rows[self._n]
        r.fill(np.nan)
        r[_T] = t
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
        zp = tick.zmp_prediction
        if zp is not None and len(zp):
            stride = -(-len(zp) // MAX_PREDICTION_POINTS)
            self._pred.append(np.array(zp[::stride], dtype=np.float32))
        else:
            self._pred.append(None)
        for name, value in tick.tracking_error.items():
            series = self._track.get(name)
            if series is None:
                color = TRACKING_PALETTE[len(self._track) % len(TRACKING_PALETTE)]
                series = self._track[name] = []
                self._series(f"tracking/{_entity_part(name)}", f"{name} [m]", color)
            series.append((t, float(value)))
        if self._recorded % self._trail_every == 0:
            if self._trail_n == len(self._trail):
                self._trail = np.concatenate([self._trail, np.empty_like(self._trail)])
                self._trail_t = np.concatenate([self._trail_t, np.empty_like(self._trail_t)])
            self._trail[self._trail_n] = tick.com
            self._trail_t[self._trail_n] = t
            self._trail_n += 1
            self._trail_rows.append((t, self._trail_n))
        if t >= self._next_change_t - 1e-9:
            self._advance_timing(t)
        self._recorded += 1
        self._n += 1
        if tick.body_positions is not None and tick.body_quaternions is not None:
            if len(self._mesh_names) == len(tick.body_positions):
                self._buffer_poses(t, self._mesh_names, tick.body_positions, tick.body_quaternions)
            elif not self._pose_mismatch_warned:
                self._pose_mismatch_warned = True
                log.warning(
                    "ticks carry %d body poses but %d body meshes were logged; "
                    "body poses from ticks are not recorded",
                    len(tick.body_positions),
                    len(self._mesh_names),
                )
        if self._n == self._cap:
            self._flush_ticks()

    def _flush_ticks(self) -> None:
        n = self._n
        if n == 0 and not self._state_rows:
            return
        send = self._rec.send_columns
        rows = self._rows[:n]
        times = rows[:, _T]

        def index(mask: np.ndarray | None = None) -> list[rr.TimeColumn]:
            return [rr.TimeColumn(TIMELINE, duration=times if mask is None else times[mask])]

        if n:
            send("robot/com", index(), rr.Points3D.columns(positions=rows[:, _COM]))
            send("robot/zmp", index(), rr.Points3D.columns(positions=rows[:, _ZMP]))
            send("robot/capture_point", index(), rr.Points3D.columns(positions=rows[:, _CP]))
            ref = ~np.isnan(rows[:, _COM_REF.start])
            if ref.any():
                send(
                    "robot/com_reference",
                    index(ref),
                    rr.Points3D.columns(positions=rows[ref, _COM_REF]),
                )
            send(
                "plan/moving_box",
                index(),
                rr.Boxes3D.columns(
                    centers=rows[:, _BOX_C],
                    half_sizes=0.5 * rows[:, _BOX_S],
                    quaternions=_yaw_quaternions(rows[:, _BOX_YAW]),
                ),
            )
            pred = [p for p in self._pred if p is not None]
            if pred:
                has = np.array([p is not None for p in self._pred])
                # Equal lengths (the usual case) go as one (rows, K, 3) array: rerun's fast path.
                strips = np.stack(pred) if len({len(p) for p in pred}) == 1 else pred
                send("robot/zmp_prediction", index(has), rr.LineStrips3D.columns(strips=strips))
            for side_i, side in enumerate(SIDES):
                k = _SOLE[side_i]
                m = ~np.isnan(rows[:, k])
                if m.any():
                    centers = rows[m, k : k + 3].copy()
                    centers[:, 2] += SOLE_HALF_THICKNESS
                    fill = np.where(rows[m, k + 4] > 0.5, "solid", "majorwireframe").tolist()
                    send(
                        f"robot/soles/{side}",
                        index(m),
                        rr.Boxes3D.columns(
                            centers=centers,
                            quaternions=_yaw_quaternions(rows[m, k + 3]),
                            fill_mode=fill,
                        ),
                    )
                self._flush_forces(rows, side_i, side)
            send("mpc/solve_ms", index(), rr.Scalars.columns(scalars=rows[:, _MPC_MS]))
            for a, axis in enumerate("xyz"):
                send(
                    f"mpc/margin/{axis}",
                    index(),
                    rr.Scalars.columns(scalars=rows[:, _MARGIN + a]),
                )
        for name, series in self._track.items():
            if series:
                arr = np.asarray(series)
                send(
                    f"tracking/{_entity_part(name)}",
                    [rr.TimeColumn(TIMELINE, duration=arr[:, 0])],
                    rr.Scalars.columns(scalars=arr[:, 1]),
                )
                series.clear()
        if self._trail_rows:
            self._flush_trail()
        if self._state_rows:
            send(
                "timing/adapted",
                [rr.TimeColumn(TIMELINE, duration=[r[0] for r in self._state_rows])],
                rr.StateChange.columns(state=[r[1] for r in self._state_rows]),
            )
            self._state_rows.clear()
        self._n = 0
        self._pred.clear()

    def _flush_forces(self, rows: np.ndarray, side_i: int, side: str) -> None:
        k, at = _FORCE[side_i], _FORCE_AT[side_i]
        m = ~np.isnan(rows[:, k])
        if not m.any():
            return
        times = [rr.TimeColumn(TIMELINE, duration=rows[m, _T])]
        f = rows[m, k : k + 3]
        self._rec.send_columns(f"forces/{side}", times, rr.Scalars.columns(scalars=f[:, 2]))
        origins = rows[m, at : at + 3]
        origins = np.where(np.isnan(origins), 0.0, origins)
        shown = np.linalg.norm(f, axis=1) > 1e-6
        if shown.any():
            cols = rr.Arrows3D.columns(vectors=FORCE_SCALE * f[shown], origins=origins[shown])
            cols = cols.partition(shown.astype(np.int32))
        else:
            cols = rr.Arrows3D.columns(vectors=np.zeros((0, 3)), origins=np.zeros((0, 3)))
            cols = cols.partition(np.zeros(int(m.sum()), dtype=np.int32))
        self._rec.send_columns(f"robot/contact_forces/{side}", times, cols)

    def _flush_trail(self) -> None:
        strips = []
        for t, count in self._trail_rows:
            lo = 0
            if self._trail_seconds is not None:
                lo = int(np.searchsorted(self._trail_t[:count], t - self._trail_seconds))
            strips.append(self._trail[lo:count].copy())
        times = [r[0] for r in self._trail_rows]
        self._rec.send_columns(
            "robot/com_trail",
            [rr.TimeColumn(TIMELINE, duration=times)],
            rr.LineStrips3D.columns(strips=strips),
        )
        if self._band_h > 0.0:
            h = self._band_h
            x = np.asarray(times)
            ends = [np.column_stack([x, np.full(len(x), y)]) for y in (-0.3 * h, 2.7 * h)]
            self._rec.send_columns(
                "timing/bands/now",
                [rr.TimeColumn(TIMELINE, duration=times)],
                rr.LineStrips2D.columns(strips=np.stack(ends, axis=1)),
            )
        self._trail_rows.clear()

    # ------------------------------------------------------------------ bodies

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
        self._buffer_poses(float(t), names, positions, quaternions_xyzw)

    def _buffer_poses(
        self, t: float, names: Sequence[str], positions: np.ndarray, quaternions: np.ndarray
    ) -> None:
        if names is not self._pose_names and tuple(names) != self._pose_names:
            self._flush_poses()
            self._pose_names = tuple(names)
            for name in self._pose_names:
                self._body_path(name)
            b = len(self._pose_names)
            self._pose_p = np.empty((b, self._cap, 3))
            self._pose_q = np.empty((b, self._cap, 4))
        b = len(self._pose_names)
        if np.shape(positions) != (b, 3) or np.shape(quaternions) != (b, 4):
            raise InputError(
                f"body poses for {b} bodies need positions (B, 3) and quaternions (B, 4), "
                f"got {np.shape(positions)} and {np.shape(quaternions)}"
            )
        k = self._pose_n
        self._pose_t[k] = t
        self._pose_p[:, k] = positions
        self._pose_q[:, k] = quaternions
        self._pose_n = k + 1
        if self._pose_n == self._cap:
            self._flush_poses()

    def _flush_poses(self) -> None:
        n = self._pose_n
        if n == 0:
            return
        index = [rr.TimeColumn(TIMELINE, duration=self._pose_t[:n])]
        for i, name in enumerate(self._pose_names):
            self._rec.send_columns(
                self._body_paths[name],
                index,
                rr.Transform3D.columns(
                    translation=self._pose_p[i, :n], quaternion=self._pose_q[i, :n]
                ),
            )
        self._pose_n = 0

    # ------------------------------------------------------------------ events

    def log_push(
        self,
        t: float,
        direction: np.ndarray,
        magnitude: float,
        point: np.ndarray,
        duration: float,
        force: float | None = None,
    ) -> None:
        """A push: an arrow ending at ``point`` (the CoM) while it acts, and an event.

        May be called on every tick the push acts; the arrow then follows the point.

        Args:
            t: time [s].
            direction: (3,) unit direction (world).
            magnitude: push acceleration [m/s²].
            point: (3,) where the arrow ends [m] (the CoM).
            duration: push duration [s]; the arrow is shown at least
                :data:`PUSH_SHOW_MIN`.
            force: the push as a force [N], if the plant applies one.
        """
        d = np.asarray(direction, dtype=float).reshape(3)
        key = (float(magnitude), float(duration), tuple(np.round(d, 9)))
        ongoing = key == self._push_key and t < self._push_clear_t
        vector = PUSH_SCALE * float(magnitude) * d
        label = f"push {magnitude:.1f} m/s² for {duration * 1e3:.0f} ms"
        if force is not None:
            label += f" ({force:.0f} N)"
        self._at(t)
        self._rec.log(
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
        self._rec.log("events", rr.TextLog(f"{label} along ({dtxt}) at t={t:.2f} s", level="WARN"))
        self._at(self._push_clear_t)
        self._rec.log("robot/push", rr.Clear(recursive=False))

    def log_fapa(self, t: float, solve_ms: float, success: bool, adapted: bool) -> None:
        """One FAPA solve at time t [s]: solve time [ms], cumulative failures and adaptations."""
        if not success:
            self._fapa_failures += 1
        if adapted:
            self._fapa_adaptations += 1
        self._at(t)
        self._rec.log("fapa/solve_ms", rr.Scalars(float(solve_ms)))
        self._rec.log("fapa/failures", rr.Scalars(float(self._fapa_failures)))
        self._rec.log("fapa/adaptations", rr.Scalars(float(self._fapa_adaptations)))
        if not success:
            self._rec.log(
                "events",
                rr.TextLog(
                    f"FAPA found no adapted plan at t={t:.2f} s ({solve_ms:.1f} ms)", level="WARN"
                ),
            )

    # ------------------------------------------------------------------ closing

    def flush(self) -> None:
        """Send every buffered tick and body pose to the file."""
        self._flush_ticks()
        self._flush_poses()
        self._rec.flush()

    def close(self, ok: bool = True) -> Path | None:
        """Finish the recording.

        Args:
            ok: keep it: the file is renamed from ``<path>.part`` to ``path``.
                Otherwise the partial file is deleted.

        Returns:
            ``path`` when kept, else None. Closing twice returns the first result.
        """
        if self._closed:
            return self._result
        self._closed = True
        try:
            if ok:
                self._flush_ticks()
                self._flush_poses()
            self._rec.flush()
        except BaseException:
            ok = False
            raise
        finally:
            self._rec.disconnect()
            if ok:
                os.replace(self.part, self.path)
                self._result = self.path
                log.info("recording written to %s", self.path)
            else:
                self.part.unlink(missing_ok=True)
        return self._result

    def __enter__(self) -> RunRecorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close(ok=exc_type is None)
