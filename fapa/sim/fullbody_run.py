"""A full-body robot behind the run loop's plant protocol: commands to whole-body references.

Each :class:`fapa.sim.plant.Command` becomes a
:class:`fapa.kinematics.WholeBodyReference` (the reference CoM of the tick,
its velocity and ZMP at the tick's end, the soles with the swing sole through
:class:`fapa.sim.clearance.SwingClearance`) and steps
:class:`fapa.sim.fullbody.FullBodyPlant`, which controls from its sensors.
Pushes become forces mass × acceleration on the base. The simulation's truth
is read here only to judge (falls) and to score the estimate.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable
from typing import Any

import mujoco
import numpy as np

from fapa.kinematics import SoleReference, Support, WholeBodyReference
from fapa.plan import Plan
from fapa.robot import RobotParams
from fapa.sim import mjcf
from fapa.sim.clearance import ClearanceOptions, SwingClearance
from fapa.sim.fullbody import FullBodyPlant, PlantOptions
from fapa.sim.plant import Command
from fapa.sim.push import Push
from fapa.sim.sensors import Sensing
from fapa.stabilizer import DcmStabilizer, Stabilizer, stabilizer_gains
from fapa.swing import SwingState
from fapa.telemetry import SoleFrame
from fapa.viz import BodyMesh
from fapa.world import Block

log = logging.getLogger(__name__)

LANDED = (0.05, 0.15)
"""Largest distance [m] and yaw error [rad] of a sole from its last footstep in a completed run."""
_SWING_OF: dict[str, str] = {"left": "right", "right": "left"}
_SUPPORTS: dict[str, Support] = {"double": "double", "left": "left", "right": "right"}


def _norm(v: np.ndarray) -> float:
    """Euclidean norm of a vector, as np.linalg.norm computes it (√(v·v)) without its wrapping."""
    return math.sqrt(float(v @ v))


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values) if values else np.zeros(1)
    return {
        "median": round(float(np.median(a)), 6),
        "p95": round(float(np.percentile(a, 95)), 6),
        "max": round(float(a.max()), 6),
    }


class FullBodyRunPlant:
    """A full-body plant behind :class:`fapa.sim.plant.Plant` (see the module docstring).

    Args:
        robot: a full-body robot.
        blocks: terrain blocks of the scene.
        plan: the footstep plan (its first two footsteps are the initial soles).
        pushes: pushes to apply.
        options: plant options.
        clearance: swing clearance options.
        sensing: ``"noisy"`` or ``"ideal"`` sensors.
        seed: seed of the sensor noise.
    """

    def __init__(
        self,
        robot: RobotParams,
        blocks: Iterable[Block],
        plan: Plan,
        pushes: tuple[Push, ...],
        options: PlantOptions | None = None,
        clearance: ClearanceOptions | None = None,
        sensing: Sensing = "noisy",
        seed: int = 0,
    ) -> None:
        blocks = list(blocks)
        feet = {f.side: f for f in plan.steps[:2]}
        self.robot = robot
        self.plant = FullBodyPlant(
            robot,
            SoleReference(feet["left"].position, feet["left"].theta),
            SoleReference(feet["right"].position, feet["right"].theta),
            blocks,
            ground=False,
            options=options,
            sensing=sensing,
            seed=seed,
        )
        self.mass = self.plant.mass
        self.set_pushes(pushes)
        self.clearance = SwingClearance(blocks, robot.foot_length, robot.foot_width, clearance)
        self._mesh_bodies = sorted({m.body for m in mjcf.visual_meshes(self.plant.model)})
        self._errors: dict[str, float] = {}
        self._support = "double"
        self._last: dict[str, SwingState] = {}
        self._scores: dict[str, list[float]] = {"com": [], "com_velocity": [], "capture": []}

    # -- what the loop reads -------------------------------------------------------

    def measure_com(self) -> tuple[np.ndarray, np.ndarray]:
        return self.plant.measured_com()

    def pushed_velocity(self) -> np.ndarray:
        """The estimator's CoM velocity change of the last tick beyond contacts and gravity."""
        return self.plant.estimator.last_unexplained.copy()

    def set_pushes(self, pushes: tuple[Push, ...]) -> None:
        self.plant.clear_pushes()
        for p in pushes:
            self.plant.apply_push((self.mass * p.acceleration).tolist(), p.t, p.duration)

    def stabilizer(self, eta: float, dt: float) -> Stabilizer:
        return DcmStabilizer(eta, stabilizer_gains(self.robot.extra, self.robot.name), dt)

    def failure(self) -> str | None:
        return self.plant.fall_reason()

    def off_plan(self, plan: Plan) -> str | None:
        """Both soles on the last two footsteps (within ``LANDED``) and both loaded (truth)."""
        poses = dict(zip(("left", "right"), self.plant.sole_poses(), strict=True))
        loads = dict(zip(("left", "right"), self.plant.contact_forces(), strict=True))
        for f in plan.steps[-2:]:
            pose = poses[f.side]
            miss = float(np.linalg.norm(pose.position - f.position))
            if miss > LANDED[0] or abs(pose.yaw - f.theta) > LANDED[1]:
                return f"the {f.side} sole ended {miss:.3f} m from its last footstep"
            if loads[f.side].normal <= 0.0:
                return f"the {f.side} sole is not on the ground at the end"
        return None

    def steps_taken(self, plan: Plan, t: float) -> int:
        """Touchdowns sensed by the ankle force/torque sensors."""
        return int(sum(self.plant.estimator.touchdowns))

    def timing(self) -> dict[str, float]:
        pt = self.plant.timing()
        return {"plant.ik": pt.ik, "plant.mj_step": pt.physics, "plant.estimation": pt.measurement}

    # -- stepping ------------------------------------------------------------------

    def step(self, command: Command, dt: float) -> None:
        feet = {"left": command.left, "right": command.right}
        swing = _SWING_OF.get(command.support)
        if command.support != self._support:
            if swing is not None:
                self.clearance.start(self._last.get(swing, feet[swing]))
            elif self.clearance.gap > 0.005:
                log.warning(
                    "the swing sole reference landed %.1f mm short of the gait generator's "
                    "(terrain clearance)",
                    1e3 * self.clearance.gap,
                )
            self._support = command.support
        self._last = feet
        soles = {
            side: (
                self.clearance.step(s)
                if side == swing
                else SoleReference(s.position, s.yaw, s.velocity, s.yaw_rate)
            )
            for side, s in feet.items()
        }
        ref = WholeBodyReference(
            com=command.com_now.com,
            com_velocity=command.com_reference.com_velocity,
            left=soles["left"],
            right=soles["right"],
            support=_SUPPORTS[command.support],
            zmp=command.com_reference.zmp,
        )
        sol = self.plant.step(ref, dt)
        self._errors = {"com": _norm(sol.com_error)}
        if swing is not None:
            err = sol.left_error if swing == "left" else sol.right_error
            self._errors["swing_foot"] = _norm(err[:3])
        self._score()

    def _score(self) -> None:
        """The estimate against the simulation's truth (read for scoring only)."""
        c, v = self.plant.true_com()
        ce, ve = self.plant.measured_com()
        eta = self.robot.eta
        s = self._scores
        dc, dv = ce - c, ve - v
        s["com"].append(_norm(dc))
        s["com_velocity"].append(_norm(dv))
        s["capture"].append(_norm(dc[:2] + dv[:2] / eta))

    def _last_scores(self) -> dict[str, float]:
        """This tick's |estimate − truth|: CoM [m], CoM velocity [m/s], capture point [m]."""
        s = self._scores
        if not s["capture"]:
            return {}
        return {
            "com": s["com"][-1],
            "com_velocity": s["com_velocity"][-1],
            "capture_point": s["capture"][-1],
        }

    def estimation(self) -> dict[str, Any]:
        """Estimate minus truth over the run: CoM [m], CoM velocity [m/s], capture point [m]."""
        s = self._scores
        return {
            "sensing": "noisy" if self.plant.sensors.params.force.noise > 0 else "ideal",
            "com_m": _stats(s["com"]),
            "com_velocity_mps": _stats(s["com_velocity"]),
            "capture_point_m": _stats(s["capture"]),
        }

    # -- recording -----------------------------------------------------------------

    def meshes(self) -> list[BodyMesh]:
        """One merged mesh per body, vertices in the body frame."""
        by_body: dict[int, list[Any]] = {}
        for m in mjcf.visual_meshes(self.plant.model):
            by_body.setdefault(m.body, []).append(m)
        out = []
        for body in self._mesh_bodies:
            verts, faces, offset = [], [], 0
            for m in by_body[body]:
                rot = np.zeros(9)
                mujoco.mju_quat2Mat(rot, np.asarray(m.quaternion, dtype=float))
                verts.append(np.asarray(m.vertices) @ rot.reshape(3, 3).T + m.position)
                faces.append(np.asarray(m.faces) + offset)
                offset += len(m.vertices)
            r, g, b, a = (float(c) for c in by_body[body][0].rgba)
            out.append(
                BodyMesh(
                    by_body[body][0].body_name,
                    np.concatenate(verts),
                    np.concatenate(faces),
                    (r, g, b, a),
                )
            )
        return out

    def annotate(self) -> dict[str, Any]:
        left, right = self.plant.sole_poses()
        fl, fr = self.plant.tick_contact_forces()
        pos, quat_wxyz = self.plant.body_poses()
        idx = self._mesh_bodies
        return {
            "sole_measured": (
                SoleFrame("left", left.position, left.yaw, float(fl[2]) > 1.0),
                SoleFrame("right", right.position, right.yaw, float(fr[2]) > 1.0),
            ),
            "contact_forces": {"left": fl, "right": fr},
            "tracking_error": dict(self._errors),
            "estimation_error": self._last_scores(),
            "body_positions": pos[idx],
            "body_quaternions": quat_wxyz[idx][:, [1, 2, 3, 0]],
        }
