"""Footstep plans: footsteps, timing, subplans, the plan override and validation.

Conventions (used by IS-MPC, FAPA and the plants alike):

* ``plan.steps[0]`` and ``plan.steps[1]`` are the two feet at the start;
  ``steps[0]`` is the foot that lifts first, ``steps[1]`` the first support.
* Footstep ``j >= 1`` owns the phase pair (T_ds^j, T_ss^j). Its double support
  starts at t_s^j and moves the moving-box centre from anchor ``j-1`` to anchor
  ``j``; in its single support foot ``j`` supports while the other foot swings
  from footstep ``j-1`` to footstep ``j+1``.
* Anchors are the footstep centres, except the first (the midpoint of the two
  initial feet, where the ZMP rests at the start) and the last (the midpoint of
  the two final feet, where the robot comes to rest). The last footstep's
  single support is the final standing phase: nothing swings.
* Times are relative to the start of the plan. The plan starts with an
  initial standing phase of ``t_init`` (ZMP held between the feet) so the CoM
  can start moving toward the first support foot: t_s^1 = t_init.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Literal

import numpy as np

from fapa.errors import PlanError

if TYPE_CHECKING:
    from fapa.robot import RobotParams
    from fapa.world import World

Side = Literal["left", "right"]


@dataclass(frozen=True)
class Footstep:
    """One footstep of a plan.

    Attributes:
        x: sole centre x [m] (world).
        y: sole centre y [m] (world).
        z: sole height [m] (world).
        theta: yaw [rad].
        t_ds: duration of the double support that brings the ZMP onto it [s].
        t_ss: duration of the single support on it [s].
        side: ``"left"`` or ``"right"``.
    """

    x: float
    y: float
    z: float
    theta: float
    t_ds: float
    t_ss: float
    side: Side

    @property
    def position(self) -> np.ndarray:
        """(x, y, z) [m]."""
        return np.array([self.x, self.y, self.z])

    @property
    def duration(self) -> float:
        """t_ds + t_ss [s]."""
        return self.t_ds + self.t_ss

    def other_side(self) -> Side:
        """The opposite foot."""
        return "right" if self.side == "left" else "left"


def rotation(theta: float) -> np.ndarray:
    """2D rotation matrix R(θ) (2, 2)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Phase:
    """Where a plan is at a given time.

    Attributes:
        step: index l of the current footstep (≥ 1).
        t_start: start time t_s^l of its double support [s].
        in_double_support: True during the double support of step l.
        t_in_phase: time since the start of the current phase [s].
        phase_duration: duration of the current phase [s].
        finished: the plan's last phase is over.
    """

    step: int
    t_start: float
    in_double_support: bool
    t_in_phase: float
    phase_duration: float
    finished: bool

    @property
    def progress(self) -> float:
        """Fraction of the current phase elapsed, in [0, 1]."""
        if self.phase_duration <= 0.0:
            return 1.0
        return min(max(self.t_in_phase / self.phase_duration, 0.0), 1.0)


@dataclass(frozen=True)
class Plan:
    """A footstep plan (see the module docstring for the conventions).

    Attributes:
        steps: the footsteps, at least three.
        t_init: initial standing phase before the first double support [s].
    """

    steps: tuple[Footstep, ...]
    t_init: float = 1.0
    # derived arrays, computed once in __post_init__ (the plan is immutable)
    _starts: np.ndarray = field(init=False, repr=False, compare=False)
    _t_ds: np.ndarray = field(init=False, repr=False, compare=False)
    _anchors: np.ndarray = field(init=False, repr=False, compare=False)
    _ds_ends: np.ndarray = field(init=False, repr=False, compare=False)
    _widths: np.ndarray = field(init=False, repr=False, compare=False)
    _moves: np.ndarray = field(init=False, repr=False, compare=False)
    _end: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.steps) < 3:
            raise PlanError(
                f"a plan needs at least 3 footsteps (two initial feet and one step), "
                f"got {len(self.steps)}"
            )
        # Derived arrays, computed once (the plan is immutable).
        n = len(self.steps)
        starts = np.zeros(n)
        acc = self.t_init
        for j in range(1, n):
            starts[j] = acc
            acc += self.steps[j].duration
        pos = np.array([f.position for f in self.steps])
        anchors = pos.copy()
        anchors[0] = 0.5 * (pos[0] + pos[1])
        anchors[n - 1] = 0.5 * (pos[n - 2] + pos[n - 1])
        t_ds = np.array([f.t_ds for f in self.steps])
        object.__setattr__(self, "_starts", starts)
        object.__setattr__(self, "_t_ds", t_ds)
        object.__setattr__(self, "_anchors", anchors)
        # the box moves from anchor j-1 to j over [starts[j], starts[j] + widths[j]]
        object.__setattr__(self, "_ds_ends", starts[1:] + t_ds[1:])
        object.__setattr__(self, "_widths", np.maximum(t_ds, 1e-12))
        object.__setattr__(self, "_moves", anchors[1:] - anchors[:-1])
        object.__setattr__(self, "_end", float(acc))
        for name in ("_starts", "_t_ds", "_anchors", "_ds_ends", "_widths", "_moves"):
            getattr(self, name).setflags(write=False)  # a plan may be shared (fapa.run.prepare)

    def __len__(self) -> int:
        return len(self.steps)

    @property
    def start_times(self) -> np.ndarray:
        """t_s^j for every footstep (entry 0, unused, is 0) [s]."""
        return self._starts.copy()

    @property
    def duration(self) -> float:
        """Time until the end of the last phase [s]."""
        return self._end

    def executed(self, t: float) -> int:
        """Footsteps [0, n) placed by time ``t`` [s]: the two initial ones and those started."""
        return 2 + int(np.count_nonzero(self.start_times[2:] <= t + 1e-9))

    def anchor(self, j: int) -> np.ndarray:
        """Moving-box centre (x, y, z) [m] held after the double support of step j."""
        n = len(self.steps)
        return self._anchors[min(max(j, 0), n - 1)].copy()

    def phase_at(self, t: float) -> Phase:
        """The phase at time t [s]."""
        starts = self._starts
        n = len(self.steps)
        if t < starts[1] - 1e-9:  # initial standing phase: part of step 1's double support
            f1 = self.steps[1]
            return Phase(1, float(starts[1]), True, float(t - starts[1]), f1.t_ds, False)
        l = 1
        while l + 1 < n and starts[l + 1] <= t + 1e-9:
            l += 1
        f = self.steps[l]
        t_rel = float(t - starts[l])
        finished = bool(t_rel >= f.duration - 1e-9 and l == n - 1)
        if t_rel < f.t_ds - 1e-9:
            return Phase(l, float(starts[l]), True, t_rel, f.t_ds, finished)
        return Phase(l, float(starts[l]), False, t_rel - f.t_ds, f.t_ss, finished)

    def support_footstep(self, t: float) -> Footstep:
        """The footstep whose frame the MPC uses at t: the current step's footstep."""
        return self.steps[self.phase_at(t).step]

    def box_centres(self, times: np.ndarray) -> np.ndarray:
        """Moving-box centre (N, 3) [m] (world frame) at the given times [s].

        Piecewise linear: it moves from anchor j-1 to anchor j during the double
        support of step j (the paper's sigmoid σ), and is held otherwise.
        """
        times = np.asarray(times, dtype=float)
        starts = self._starts
        n = len(self.steps)
        if times.size == 0:
            return np.zeros((0, 3))
        # Only transitions that end after the first time and start before the last matter.
        j0 = int(self._ds_ends.searchsorted(times[0], side="left")) + 1
        j1 = int(starts[1:].searchsorted(times[-1], side="right")) + 1
        j0, j1 = min(j0, n), min(max(j1, j0), n)
        out = np.empty((times.size, 3))
        out[:] = self._anchors[j0 - 1]
        if j1 > j0:
            ramp = (times[:, None] - starts[None, j0:j1]) / self._widths[None, j0:j1]
            sig = np.minimum(np.maximum(ramp, 0.0), 1.0)  # np.clip's values, without its wrapping
            out += sig @ self._moves[j0 - 1 : j1 - 1]
        return out

    def subplan(self, l: int, count: int) -> tuple[Footstep, ...]:
        """Footsteps l .. l+count (the paper's P̂^l with F = count), clipped at the plan's end."""
        if l < 1 or l >= len(self.steps):
            raise PlanError(f"subplan index {l} outside 1..{len(self.steps) - 1}")
        return self.steps[l : l + count + 1]

    def override(self, l: int, adapted: Sequence[Footstep]) -> Plan:
        """The footstep plan override: footsteps l .. l+len(adapted)-1 replaced.

        The part of the plan after the adapted subplan is unchanged.
        """
        if l < 1 or l + len(adapted) > len(self.steps):
            raise PlanError(
                f"override of {len(adapted)} footsteps at {l} does not fit "
                f"a plan of {len(self.steps)}"
            )
        for k, f in enumerate(adapted):
            if f.side != self.steps[l + k].side:
                raise PlanError(f"override changes the side of footstep {l + k}")
        return Plan(self.steps[:l] + tuple(adapted) + self.steps[l + len(adapted) :], self.t_init)

    def with_step(self, j: int, **changes: float) -> Plan:
        """A copy with footstep j's fields changed (e.g. ``x=0.3``)."""
        steps = list(self.steps)
        steps[j] = replace(steps[j], **changes)  # type: ignore[arg-type]  # float fields only
        return Plan(tuple(steps), self.t_init)


def kinematic_margin(prev: Footstep, nxt: Footstep, robot: RobotParams) -> float:
    """Smallest slack of the kinematic region inequalities (12) [m]: ≥ 0 inside.

    Only the planar part; the height and yaw bounds are checked apart.
    """
    v = robot.region_for(nxt.side)
    r = rotation(prev.theta)
    d = np.array([nxt.x - prev.x, nxt.y - prev.y])
    verts = v @ r.T
    edges = np.roll(verts, -1, axis=0) - verts
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return float(np.min(np.einsum("ij,ij->i", normals, d[None, :] - verts)))


def validate_plan(plan: Plan, world: World, robot: RobotParams, tol: float = 1e-6) -> None:
    """Check a plan against the world and the robot's gait bounds.

    Checks every footstep on a patch at the patch's height, alternating sides,
    consecutive footsteps in the kinematic region (12) with the height and yaw
    bounds, and the timings within (13) (the final standing phase excepted).

    Raises:
        PlanError: naming the footstep and the violated bound.
    """
    b = robot.bounds
    n = len(plan.steps)
    for j, f in enumerate(plan.steps):
        vals = (f.x, f.y, f.z, f.theta, f.t_ds, f.t_ss)
        if not all(math.isfinite(v) for v in vals):
            raise PlanError(f"footstep {j}: non-finite value in {vals}")
        patch = world.patch_at(np.array([f.x, f.y]), z=f.z)
        if patch is None:
            raise PlanError(
                f"footstep {j} at ({f.x:.3f}, {f.y:.3f}, {f.z:.3f}) is not on any patch "
                "(reduced by the foot radius) at that height"
            )
        if j == 0:
            continue
        prev = plan.steps[j - 1]
        if f.side == prev.side:
            raise PlanError(f"footstep {j}: side {f.side!r} repeats footstep {j - 1}'s")
        m = kinematic_margin(prev, f, robot)
        if m < -tol:
            raise PlanError(
                f"footstep {j}: outside the kinematic region of footstep {j - 1} by {-m:.3f} m"
            )
        dz = f.z - prev.z
        if not b.dz.contains(dz, tol):
            raise PlanError(
                f"footstep {j}: height change {dz:+.3f} m outside [{b.dz.low}, {b.dz.high}]"
            )
        dth = f.theta - prev.theta
        if not b.dtheta.contains(dth, tol):
            raise PlanError(
                f"footstep {j}: yaw change {dth:+.3f} rad outside [{b.dtheta.low}, {b.dtheta.high}]"
            )
        if not b.t_ds.contains(f.t_ds, tol):
            raise PlanError(
                f"footstep {j}: double support {f.t_ds:.3f} s outside [{b.t_ds.low}, {b.t_ds.high}]"
            )
        last = j == n - 1
        if last:
            if f.t_ss < 0.0:
                raise PlanError(f"footstep {j}: final standing time {f.t_ss} s is negative")
        elif not b.t_ss.contains(f.t_ss, tol):
            raise PlanError(
                f"footstep {j}: single support {f.t_ss:.3f} s outside [{b.t_ss.low}, {b.t_ss.high}]"
            )


def _polyline(
    waypoints: Sequence[Sequence[float]], step_length: float, step_width: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The checked waypoints (K, 2), their segments (K − 1, 2) and lengths (K − 1,) [m]."""
    pts = np.asarray(waypoints, dtype=float)
    if pts.ndim != 2 or pts.shape[0] < 2 or pts.shape[1] != 2:
        raise PlanError("walk generator: waypoints must be a list of at least two [x, y] points")
    if not np.all(np.isfinite(pts)):
        raise PlanError("walk generator: waypoints must be finite")
    if not (step_length > 0.0 and step_width > 0.0):
        raise PlanError("walk generator: step_length and step_width must be positive")
    seg = np.diff(pts, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    if np.any(lengths <= 0.0):
        raise PlanError("walk generator: consecutive waypoints must differ")
    return pts, seg, lengths


def walk_plan(
    waypoints: Sequence[Sequence[float]],
    step_length: float,
    step_width: float,
    t_ds: float,
    t_ss: float,
    heights: World | None = None,
    first: Side = "left",
    final_stand: float = 1.0,
    t_init: float = 1.0,
    max_footsteps: int | None = None,
) -> Plan:
    """Generate a straight-segment walk along a polyline.

    Footsteps alternate around the polyline, ``step_width`` apart, advancing by
    at most ``step_length`` per step; each footstep takes the height of the
    patch under it (when ``heights`` is given) and the yaw of its segment.

    Args:
        waypoints: (K ≥ 2, 2) polyline [m]; the robot starts at the first point.
        step_length: largest forward advance per footstep [m].
        step_width: lateral distance between the two feet [m].
        t_ds: nominal double support [s].
        t_ss: nominal single support [s].
        heights: world giving each footstep's height (the patch under it).
        first: the foot that lifts first.
        final_stand: duration of the final standing phase [s].
        t_init: initial standing phase [s].
        max_footsteps: refuse, before building it, a plan of more footsteps.

    Raises:
        PlanError: malformed or non-finite waypoints, a non-positive step
            length or width, repeated waypoints, or too many footsteps.
    """
    pts, seg, lengths = _polyline(waypoints, step_length, step_width)
    total = float(lengths.sum())
    if not math.isfinite(total / step_length):
        raise PlanError("walk generator: the path is too long for its step_length")
    nsteps = max(1, math.ceil(total / step_length - 1e-9))
    if max_footsteps is not None and nsteps + 3 > max_footsteps:
        sim = t_init + (nsteps + 2) * (t_ds + t_ss) + final_stand
        raise PlanError(
            f"the walk makes {nsteps + 3} footsteps, more than max_footsteps = {max_footsteps}; "
            f"set max_footsteps = {nsteps + 3} in [plan] to allow it (about {sim:.0f} s of "
            "simulated time; memory and run time grow with it)"
        )
    s_values = np.linspace(0.0, total, nsteps + 1)

    def at(s: float) -> tuple[np.ndarray, float]:
        acc = 0.0
        for k in range(len(seg)):
            if s <= acc + lengths[k] + 1e-12 or k == len(seg) - 1:
                u = (s - acc) / lengths[k]
                return pts[k] + u * seg[k], math.atan2(seg[k][1], seg[k][0])
            acc += lengths[k]
        raise AssertionError  # pragma: no cover

    def footstep(s: float, side: Side, tds: float, tss: float) -> Footstep:
        c, yaw = at(s)
        sign = 1.0 if side == "left" else -1.0
        p = c + sign * 0.5 * step_width * np.array([-math.sin(yaw), math.cos(yaw)])
        z = 0.0
        if heights is not None:
            h = heights.height_at(p)
            z = 0.0 if h is None else float(h)
        return Footstep(float(p[0]), float(p[1]), z, yaw, tds, tss, side)

    other: Side = "right" if first == "left" else "left"
    steps = [footstep(0.0, first, 0.0, 0.0), footstep(0.0, other, t_ds, t_ss)]
    side = first
    for k in range(1, nsteps + 1):
        steps.append(footstep(float(s_values[k]), side, t_ds, t_ss))
        side = "right" if side == "left" else "left"
    # Close with the feet side by side.
    steps.append(footstep(total, side, t_ds, final_stand))
    return Plan(tuple(steps), t_init)
