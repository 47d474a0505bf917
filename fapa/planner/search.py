"""Footstep planning: weighted A* on a footstep lattice over the world's patches.

Method. The nodes are footsteps (x, y, θ, side, patch). From a stance footstep
the next footstep, of the other side, must lie in the kinematic region (12) of
the stance footstep, and in a reduced patch shrunk by the margin whose height
differs by at most the height bounds; both sets are convex, so their
intersection Q is a convex polygon (exact, no sampling). The successors are a
small lattice of nominal steps (forward advances and widths spanning the
kinematic region, plus the step that lands on the goal; yaw changes of none,
half the yaw bounds either way and the change toward the target's direction,
or its yaw when near) each *snapped* to its nearest point of Q: every successor
satisfies (12) and lies on its patch by construction, and a footstep that must
sit on the very edge of a tread (Talos' stairs leave 3 mm) is found without a
fine lattice. A patch edge that borders a riser up moves in further by what
the sole rectangle at the successor's yaw needs to keep ``riser_clearance``
from the riser (its toe or heel would otherwise catch the riser on the next
swing). Timings are the nominal ones, which must lie within (13). The
cost of a footstep is w_step plus terms for the height change, the departure
from the nominal step, the yaw change, the yaw away from the heading aimed
for and the closeness to a patch edge; the
heuristic is the number of maximal steps to the goal (distance and yaw),
inflated by ε (weighted A*: the plan costs at most ε times the optimum). The
closed set is a lattice of cells (``resolution``, ``yaw_resolution``).

Why this method. It is the approach of IHMC's planner for Atlas and Valkyrie
(Griffin et al., 2019: A* over a footstep lattice snapped to planar regions)
and of ROS footstep_planner (ARA*, Hornung et al.): on worlds of convex
patches it is complete up to the lattice, its result is deterministic (no
random draws; ties go to the earlier node), and the search is bounded by an
expansion and a time limit. A patch graph checked first (breadth-first search
over patches no farther apart than the longest step) refuses a world with no
route at once, instead of exhausting the lattice. Randomized exploration
(Marussi et al., 2025) needs a time budget to reach a good plan, and
mixed-integer planning over convex patches (Deits & Tedrake, 2014) a MIQP
solver; both are slower to return on these worlds.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

from fapa.errors import NoPlanError, PlanError
from fapa.plan import Footstep, Plan, Side, rotation, validate_plan
from fapa.planner.params import PlannerParams, Pose
from fapa.planner.regions import (
    clip,
    kinematic_halfplanes,
    nearest_points,
    reach,
    riser_edges,
    riser_offsets,
    shrunk_patch,
)
from fapa.robot import RobotParams
from fapa.world import World

_KIN_TOL = 1e-6
"""The kinematic region is tightened by this much so plans pass validation [m]."""


@dataclass(eq=False, slots=True)
class _Node:
    """A footstep of the search: pose, side, patch, cost so far and the footstep before."""

    x: float
    y: float
    z: float
    theta: float
    side: Side
    patch: int
    g: float
    parent: _Node | None

    def footstep(self, t_ds: float, t_ss: float) -> Footstep:
        return Footstep(self.x, self.y, self.z, self.theta, t_ds, t_ss, self.side)


@dataclass(frozen=True)
class _Target:
    """Where a search segment ends: a point, the yaw to arrive with, and whether it is required."""

    pose: Pose
    yaw: float
    strict: bool

    @staticmethod
    def towards(pose: Pose, origin: tuple[float, float]) -> _Target:
        """The pose's yaw when given, else the direction from ``origin`` to it."""
        if pose.theta is not None:
            return _Target(pose, pose.theta, True)
        dx, dy = pose.x - origin[0], pose.y - origin[1]
        yaw = math.atan2(dy, dx) if math.hypot(dx, dy) > 1e-9 else 0.0
        return _Target(pose, yaw, False)


_Successors = tuple[int, float, float, Side, np.ndarray, np.ndarray, np.ndarray]
"""Successors on one patch with one yaw: patch, z, θ, side, points (N, 2), costs g, heuristics h."""


def _other(side: Side) -> Side:
    return "right" if side == "left" else "left"


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _lateral(side: Side) -> float:
    return 1.0 if side == "left" else -1.0


class FootstepPlanner:
    """Plans footsteps from a start pose to a goal over one world for one robot.

    Build once per world and robot (the patch graph and the lattice), then call
    :meth:`plan` for any start and goal.
    """

    def __init__(self, world: World, robot: RobotParams, params: PlannerParams) -> None:
        b = robot.bounds
        for name, span, v in (("t_ds", b.t_ds, params.t_ds), ("t_ss", b.t_ss, params.t_ss)):
            if not span.contains(v):
                raise PlanError(
                    f"planner: {name} = {v} s outside the robot's bounds [{span.low}, {span.high}]"
                )
        if params.final_stand < 0.0:
            raise PlanError(f"planner: final_stand = {params.final_stand} s is negative")
        self.world, self.robot, self.params = world, robot, params
        self.reach = reach(robot)
        self._shrunk = [shrunk_patch(p, params.margin) for p in world.patches]
        risers = [riser_edges(p, world) for p in world.patches]
        self._risers = [
            (p.A[r], p.b[r] - params.margin) for p, r in zip(world.patches, risers, strict=True)
        ]
        self._half_sole = (0.5 * robot.foot_length, 0.5 * robot.foot_width)
        self._riser_reach = world.foot_radius - params.riser_clearance
        self._cut: dict[tuple[int, float], tuple[np.ndarray, np.ndarray] | None] = {}
        self._centroids = [p.centroid for p in world.patches]
        self._radii = [
            float(np.max(np.hypot(*(p.vertices - c).T)))
            for p, c in zip(world.patches, self._centroids, strict=True)
        ]
        self._neighbours = self._patch_graph()
        self._offsets = {s: self._lattice(s) for s in ("left", "right")}
        self._forward = float(np.max(self._offsets["left"][:, 0]))
        ymin = float(np.min(robot.kinematic_region[:, 1]))
        ymax = float(np.max(robot.kinematic_region[:, 1]))
        self._width = min(max(params.step_width, ymin + 1e-3), ymax - 1e-3)
        # The yaw changes planned: within the bounds and max_turn; none and turn_fraction of
        # those are tried, and the change toward the target's heading is added per node.
        self._turn = (max(b.dtheta.low, -params.max_turn), min(b.dtheta.high, params.max_turn))
        f = params.turn_fraction
        self._yaws = tuple(sorted({f * self._turn[0], 0.0, f * self._turn[1]}))

    def _riser_cut(self, j: int, theta: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Half-planes of patch j that keep a sole at yaw θ clear of its risers up (None: none)."""
        A, b = self._risers[j]
        if not len(A):
            return None
        key = (j, round(theta, 4))
        if key not in self._cut:
            off = riser_offsets(A, theta, self._half_sole, self._riser_reach)
            self._cut[key] = (A, b - off) if np.any(off > 0.0) else None
        return self._cut[key]

    def _patch_graph(self) -> list[tuple[int, ...]]:
        """For each patch, itself and the patches one step can reach (height and distance)."""
        b = self.robot.bounds
        polys = [Polygon(v) if len(v) else None for v in self._shrunk]
        out = []
        for i, pi in enumerate(self.world.patches):
            row = [i] if polys[i] is not None else []
            for j, pj in enumerate(self.world.patches):
                if j == i or polys[i] is None or polys[j] is None:
                    continue
                if b.dz.contains(pj.z - pi.z) and (
                    shapely.distance(polys[i], polys[j]) <= self.reach
                ):
                    row.append(j)
            out.append(tuple(row))
        return out

    def _lattice(self, side: Side) -> np.ndarray:
        """Nominal step offsets (N, 2) [m] in the stance frame for a footstep of ``side``."""
        verts = self.robot.region_for(side)
        ys = np.abs(verts[:, 1])
        nominal = min(max(self.params.step_width, ys.min()), ys.max())
        widths = sorted({nominal, 0.5 * (ys.min() + ys.max())})
        pts = []
        poly = Polygon(verts * [1.0, _lateral(side)])  # the left region
        for w in widths:
            line = shapely.intersection(poly, shapely.LineString([(-9.0, w), (9.0, w)]))
            if line.is_empty:
                continue
            x_lo, _, x_hi, _ = line.bounds
            for x in (x_lo, 0.0, 0.25 * x_hi, 0.5 * x_hi, 0.75 * x_hi, x_hi):
                pts.append((x, _lateral(side) * w))
        return np.array(pts)

    # -- the search --------------------------------------------------------------

    def plan(self, start: Pose, goal: Pose, via: Sequence[Pose] = ()) -> Plan:
        """A plan from ``start`` through each ``via`` point to ``goal``, validated.

        Raises:
            PlanError: the start's feet are off the patches or a timing is out of bounds.
            NoPlanError: no plan exists or none was found within the limits (names why).
        """
        p = self.params
        feet = self._start_feet(start)
        path = self._path(feet, (start.x, start.y), via, goal, time.perf_counter() + p.time_limit)
        steps = (
            feet[0].footstep(0.0, 0.0),
            feet[1].footstep(p.t_ds, p.t_ss),
            *(f.footstep(p.t_ds, p.t_ss) for f in path[:-1]),
            path[-1].footstep(p.t_ds, p.final_stand),
        )
        plan = Plan(steps, p.t_init)
        validate_plan(plan, self.world, self.robot)
        return plan

    def continue_from(
        self,
        feet: tuple[Footstep, Footstep],
        goal: Pose,
        time_limit: float,
        via: Sequence[Pose] = (),
    ) -> tuple[Footstep, ...]:
        """The footsteps after ``feet`` (the last two placed, the stance one last) to ``goal``.

        The new footsteps carry the planner's timings, the last one the final stand.

        Raises:
            NoPlanError: no plan exists or none was found within ``time_limit`` [s].
        """
        nodes = []
        for f in feet:
            patch = self.world.patch_at(f.position[:2])
            if patch is None:
                raise NoPlanError(f"planner: the {f.side} foot is off every patch; cannot replan")
            nodes.append(_Node(f.x, f.y, f.z, f.theta, f.side, patch.index, 0.0, None))
        start = (feet[1].x, feet[1].y)
        path = self._path((nodes[0], nodes[1]), start, via, goal, time.perf_counter() + time_limit)
        p = self.params
        return (
            *(n.footstep(p.t_ds, p.t_ss) for n in path[:-1]),
            path[-1].footstep(p.t_ds, p.final_stand),
        )

    def _path(
        self,
        feet: tuple[_Node, _Node],
        origin: tuple[float, float],
        via: Sequence[Pose],
        goal: Pose,
        deadline: float,
    ) -> list[_Node]:
        """The searched footsteps after ``feet`` through ``via`` to ``goal``."""
        self._check_route(feet[1].patch, [*via, goal])
        node = feet[1]
        for k, pose in enumerate([*via, goal]):
            target = _Target.towards(pose, origin)
            node = self._search(node, target, final=k == len(via), deadline=deadline)
            origin = (pose.x, pose.y)
        path: list[_Node] = []
        n: _Node | None = node
        while n is not None and n.parent is not None:
            path.append(n)
            n = n.parent
        path.reverse()
        if not path:
            raise NoPlanError("planner: the feet already stand at the goal; nothing to replan")
        return path

    def _start_feet(self, start: Pose) -> tuple[_Node, _Node]:
        p = self.params
        theta = 0.0 if start.theta is None else start.theta
        out = []
        for side in (p.first, _other(p.first)):
            xy = np.array([start.x, start.y]) + rotation(theta) @ np.array(
                [0.0, 0.5 * _lateral(side) * self._width]
            )
            patch = self.world.patch_at(xy)
            if patch is None:
                raise PlanError(
                    f"planner: the start's {side} foot at ({xy[0]:.3f}, {xy[1]:.3f}) is not on any "
                    f"patch (reduced by the foot radius {self.world.foot_radius:.4f} m); move start"
                )
            out.append(
                _Node(float(xy[0]), float(xy[1]), patch.z, theta, side, patch.index, 0.0, None)
            )
        return out[0], out[1]

    def _check_route(self, stance: int, targets: Sequence[Pose]) -> None:
        """Refuse at once when no chain of patches joins patch ``stance`` to every target."""
        seen, todo = {stance}, [stance]
        while todo:
            for j in self._neighbours[todo.pop()]:
                if j not in seen:
                    seen.add(j)
                    todo.append(j)
        b = self.robot.bounds
        for t in targets:
            near = [
                i
                for i, v in enumerate(self._shrunk)
                if len(v) and shapely.distance(Polygon(v), shapely.Point(t.x, t.y)) <= self._width
            ]
            if not near:
                raise NoPlanError(
                    f"planner: no patch lies within {self._width:.2f} m of the target "
                    f"({t.x:.3f}, {t.y:.3f}); the feet cannot stand there"
                )
            if not seen.intersection(near):
                raise NoPlanError(
                    f"planner: no route to ({t.x:.3f}, {t.y:.3f}): the patches reachable from the "
                    f"start are separated from it by a gap wider than the longest step "
                    f"({self.reach:.3f} m) or a height change outside [{b.dz.low}, {b.dz.high}] m"
                )

    def _search(self, start: _Node, target: _Target, final: bool, deadline: float) -> _Node:
        p = self.params
        heap: list[tuple[float, int, _Node, bool]] = [(0.0, 0, start, False)]
        best: dict[tuple[int, int, int, str], float] = {}
        closed: set[tuple[int, int, int, str]] = set()
        counter, expansions = 1, 0
        closest = (math.inf, start)
        while heap:
            _, _, node, done = heapq.heappop(heap)
            if done:
                return node
            key = self._key(node)
            if key in closed:
                continue
            closed.add(key)
            expansions += 1
            d = self._centre_distance(node, target)
            closest = min(closest, (d, node), key=lambda c: c[0])
            if not final and d <= p.via_tolerance:
                return node
            if expansions > p.max_expansions or time.perf_counter() > deadline:
                why = (
                    f"{p.max_expansions} expansions"
                    if expansions > p.max_expansions
                    else f"the time limit of {p.time_limit} s"
                )
                raise NoPlanError(
                    f"planner: no plan to ({target.pose.x:.3f}, {target.pose.y:.3f}) within {why}; "
                    f"the closest footstep came {closest[0]:.3f} m from it"
                )
            if final:
                closing = self._closing(node, target)
                if closing is not None:
                    heapq.heappush(heap, (closing.g, counter, closing, True))
                    counter += 1
            for j, z, theta, side, q, g, h in self._successors(node, target):
                kt = round(theta / p.yaw_resolution)
                kxy = np.rint(q / p.resolution).astype(int).tolist()
                rows = zip(kxy, q.tolist(), g.tolist(), h.tolist(), strict=True)
                for (kx, ky), (x, y), gk, hk in rows:
                    k = (kx, ky, kt, side)
                    if k in closed or gk >= best.get(k, math.inf):
                        continue
                    best[k] = gk
                    succ = _Node(x, y, z, theta, side, j, gk, node)
                    heapq.heappush(heap, (gk + p.weight * hk, counter, succ, False))
                    counter += 1
        raise NoPlanError(
            f"planner: no plan to ({target.pose.x:.3f}, {target.pose.y:.3f}): all {expansions} "
            "footsteps reachable from the start were explored; the closest came "
            f"{closest[0]:.3f} m from it"
        )

    def _key(self, f: _Node) -> tuple[int, int, int, str]:
        p = self.params
        return (
            round(f.x / p.resolution),
            round(f.y / p.resolution),
            round(f.theta / p.yaw_resolution),
            f.side,
        )

    def _centre(self, f: _Node) -> np.ndarray:
        """Midpoint of the feet were the other foot beside f at the nominal width [m]."""
        off = rotation(f.theta) @ np.array([0.0, -0.5 * _lateral(f.side) * self._width])
        return np.array([f.x, f.y]) + off

    def _centre_distance(self, f: _Node, target: _Target) -> float:
        c = self._centre(f)
        return target.pose.distance(float(c[0]), float(c[1]))

    def _heading(self, f: _Node, target: _Target) -> float:
        """The yaw to head for: the target's direction, or its yaw within two steps of it [rad]."""
        c = self._centre(f)
        t = target.pose
        if t.distance(float(c[0]), float(c[1])) < 2.0 * self._forward:
            return target.yaw
        return math.atan2(t.y - c[1], t.x - c[0])

    def _successors(self, node: _Node, target: _Target) -> list[_Successors]:
        """Lattice targets snapped into (kinematic region ∩ shrunk patch), with their heuristic."""
        p, s = self.params, node
        side = _other(s.side)
        rot = rotation(s.theta)
        want = self._heading(s, target)
        lo, hi = self._turn
        dyaw = min(max(_wrap(want - s.theta), lo), hi)
        yaws = sorted({*self._yaws, dyaw})
        goal_foot = np.array([target.pose.x, target.pose.y]) + rotation(s.theta + dyaw) @ np.array(
            [0.0, 0.5 * _lateral(side) * self._width]
        )
        targets = np.vstack([self._offsets[side] @ rot.T + [s.x, s.y], goal_foot[None, :]])
        A, b = kinematic_halfplanes(s.footstep(p.t_ds, p.t_ss), self.robot, _KIN_TOL)
        nominal = np.array([p.step_length, _lateral(side) * p.step_width])
        here = np.array([s.x, s.y])
        out = []
        for j in self._neighbours[node.patch]:
            if np.hypot(*(self._centroids[j] - here)) - self._radii[j] > self.reach:
                continue
            patch = self.world.patches[j]
            q_poly = clip(self._shrunk[j], A, b)
            if not len(q_poly):
                continue
            snaps: dict[int, np.ndarray | None] = {}  # per distinct cut (None: uncut)
            for dy in yaws:
                theta = s.theta + dy
                cut = self._riser_cut(j, theta)
                if id(cut) not in snaps:
                    snaps[id(cut)] = self._snapped(q_poly, cut, targets)
                q = snaps[id(cut)]
                if q is None:
                    continue
                edge = np.min(patch.b[None, :] - q @ patch.A.T, axis=1)
                local = (q - here) @ rot
                g = (
                    node.g
                    + p.w_step
                    + p.w_height * abs(patch.z - s.z)
                    + p.w_nominal * np.linalg.norm(local - nominal, axis=1)
                    + p.w_edge * np.clip(1.0 - edge / p.comfort, 0.0, 1.0)
                    + p.w_yaw * abs(dy)
                    + p.w_heading * abs(_wrap(theta - want))
                )
                out.append(
                    (j, patch.z, theta, side, q, g, self._heuristics(q, theta, side, target))
                )
        return out

    def _snapped(
        self,
        region: np.ndarray,
        cut: tuple[np.ndarray, np.ndarray] | None,
        targets: np.ndarray,
    ) -> np.ndarray | None:
        """The distinct points of ``region`` (within ``cut``) nearest the targets, within snap."""
        q_poly = region if cut is None else clip(region, *cut)
        if not len(q_poly):
            return None
        q, dist = nearest_points(q_poly, targets)
        q = q[dist <= self.params.snap]
        if not len(q):
            return None
        _, first = np.unique(np.round(q, 6), axis=0, return_index=True)
        return q[np.sort(first)]  # distinct points, unrounded: rounding could cross an edge

    def _heuristics(self, q: np.ndarray, theta: float, side: Side, target: _Target) -> np.ndarray:
        """Steps still needed from footsteps at q (N, 2) with one yaw and side.

        The distance of the feet's midpoint to the target over the longest forward
        step and, for a required yaw, the yaw error over its bound.
        """
        off = rotation(theta) @ np.array([0.0, -0.5 * _lateral(side) * self._width])
        d = np.hypot(*(q + off - [target.pose.x, target.pose.y]).T)
        steps = d / self._forward
        if target.strict:
            yaw = abs(_wrap(target.yaw - theta)) / self._turn[1]
            steps = np.maximum(steps, yaw)
        return self.params.w_step * steps

    def _closing(self, node: _Node, target: _Target) -> _Node | None:
        """The final footstep beside ``node`` when the feet then stand at the goal."""
        p, s = self.params, node
        b = self.robot.bounds
        if target.strict and abs(_wrap(target.yaw - s.theta)) > p.yaw_tolerance:
            return None
        if self._centre_distance(s, target) > 2.0 * p.goal_tolerance:
            return None
        side = _other(s.side)
        want = np.array([s.x, s.y]) + rotation(s.theta) @ np.array(
            [0.0, _lateral(side) * self._width]
        )
        A, bk = kinematic_halfplanes(s.footstep(p.t_ds, p.t_ss), self.robot, _KIN_TOL)
        for j in self._neighbours[node.patch]:
            patch = self.world.patches[j]
            if not b.dz.contains(patch.z - s.z):
                continue
            q_poly = clip(self._shrunk[j], A, bk)
            cut = self._riser_cut(j, s.theta)
            if cut is not None and len(q_poly):
                q_poly = clip(q_poly, *cut)
            if not len(q_poly):
                continue
            q, dist = nearest_points(q_poly, want[None, :])
            mid = 0.5 * (q[0] + [s.x, s.y])
            if dist[0] <= p.goal_tolerance and target.pose.distance(*mid) <= p.goal_tolerance:
                g = node.g + p.w_step + p.w_height * abs(patch.z - s.z)
                return _Node(float(q[0, 0]), float(q[0, 1]), patch.z, s.theta, side, j, g, node)
        return None


def plan_footsteps(
    world: World,
    robot: RobotParams,
    start: Pose,
    goal: Pose,
    via: Sequence[Pose] = (),
    params: PlannerParams | None = None,
) -> Plan:
    """A validated footstep plan from ``start`` to ``goal`` (see :class:`FootstepPlanner`)."""
    return FootstepPlanner(world, robot, params or PlannerParams()).plan(start, goal, via)
