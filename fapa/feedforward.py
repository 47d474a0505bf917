"""Inverse-dynamics feed-forward: the joint torques of the desired motion with the soles loaded.

Pinocchio's RNEA at the estimated configuration, the desired velocity q̇* and
the acceleration of q̇* since the last tick gives τ_id = M a + h. The base rows
of τ_id are what the contact wrenches F_i of the supporting soles must
provide, Σ J_i,baseᵀ F_i = τ_id,base; the wrenches minimise Σ ‖F_i‖² / w_i
with the load split w_i (:meth:`InverseDynamics.load_split`; in single
support the stance wrench is then unique), and the joints get
τ = τ_id,joints − Σ J_i,jointsᵀ F_i. The servos then only correct what the
model does not predict, instead of holding the load through their deflection.

q̇* jumps where a reference does (a swing sole held back by the terrain
clearance, a sole switching between stance and swing); its difference
quotient then asks in one tick for a reaction the servos, which follow q̇*
within a few tens of ms, never produce. With a ``smoothing`` time constant
τ_a > 0 the acceleration is low-passed first, a ← a + dt / (τ_a + dt) (a* − a);
0 (the default) uses the difference quotient as it is.

The torques are clipped to each actuator's force range: beyond it a
feed-forward cannot be produced and only holds its servo saturated for the
whole tick. A fast swing leg (Talos' last step onto the stairs' top, its
sole moving 0.5 m in 0.3 s) asks the stance ankle for 500–1000 N m against
its 160 N m; unclipped, the stance ankle and knee then switch between their
limits from tick to tick and the sole's normal force with them.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dposv

from fapa.errors import InputError
from fapa.kinematics import PinocchioCentroidal, WholeBodyReference


class InverseDynamics:
    """Feed-forward joint torques of a robot (see the module docstring).

    Args:
        model: the robot's MuJoCo model (actuator order, joint armature).
        pinocchio: the robot's Pinocchio model and state map.
        sole_bodies: names of the (left, right) sole links.
        smoothing: time constant τ_a of the low-pass on the desired acceleration [s]
            (0: none).

    Raises:
        InputError: a negative or non-finite ``smoothing``.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        pinocchio: PinocchioCentroidal,
        sole_bodies: tuple[str, str],
        smoothing: float = 0.0,
    ) -> None:
        if not 0.0 <= smoothing < float("inf"):
            raise InputError(
                f"feed-forward smoothing must be a finite time >= 0 [s], got {smoothing}"
            )
        self.smoothing = smoothing
        self._accel: np.ndarray | None = None
        self.pinocchio = pinocchio
        pm = pinocchio.model
        # the rotor inertia MuJoCo adds to the actuated joints
        arm = np.zeros(pm.nv)
        for jid in range(2, pm.njoints):
            arm[pm.joints[jid].idx_v] = model.dof_armature[model.joint(pm.names[jid]).dofadr[0]]
        pm.armature = arm
        self._data = pm.createData()
        self._sole_frames = tuple(pm.getFrameId(name) for name in sole_bodies)
        names = [model.joint(int(j)).name for j in model.actuator_trnid[:, 0]]
        self._act_v = np.array([pm.joints[pm.getJointId(n)].idx_v for n in names])
        limited = model.actuator_forcelimited.astype(bool)
        self._lower = np.where(limited, model.actuator_forcerange[:, 0], -np.inf)
        self._upper = np.where(limited, model.actuator_forcerange[:, 1], np.inf)
        self._v_prev: np.ndarray | None = None
        self.last = np.zeros(model.nu)
        """Feed-forward joint torques of the last tick [N m] (actuator order)."""

    @staticmethod
    def load_split(ref: WholeBodyReference) -> tuple[float, float]:
        """Share of the weight the (left, right) soles should carry under ``ref`` [-].

        A swinging sole carries nothing; in double support the ZMP of the
        reference (its CoM when it has none) projected on the segment between
        the two sole references sets the split.
        """
        if ref.support == "left":
            return 1.0, 0.0
        if ref.support == "right":
            return 0.0, 1.0
        point = ref.zmp if ref.zmp is not None else ref.com
        left, right = ref.left.position[:2], ref.right.position[:2]
        axis = left - right
        n2 = float(axis @ axis)
        alpha = 0.5 if n2 < 1e-12 else min(max(float((point[:2] - right) @ axis / n2), 0.0), 1.0)
        return alpha, 1.0 - alpha

    def torques(
        self, ref: WholeBodyReference, qpos: np.ndarray, qdot: np.ndarray, dt: float
    ) -> np.ndarray:
        """Joint torques [N m] (actuator order) of the tick, within the actuators' force range.

        Args:
            ref: the reference of the tick (support, sole and ZMP references).
            qpos: the estimated configuration (MuJoCo layout, nq).
            qdot: q̇* of the tick (MuJoCo tangent layout, nv).
            dt: control period [s].
        """
        pm, pd = self.pinocchio.model, self._data
        q, v = self.pinocchio.to_pinocchio(qpos, qdot)
        a = np.zeros(pm.nv) if self._v_prev is None else (v - self._v_prev) / dt
        self._v_prev = v
        if self.smoothing > 0.0:
            if self._accel is not None:
                a = self._accel + dt / (self.smoothing + dt) * (a - self._accel)
            self._accel = a
        tau = pin.rnea(pm, pd, q, v, a)
        pin.computeJointJacobians(pm, pd, q)
        pin.updateFramePlacements(pm, pd)
        jacs = [
            (w, pin.getFrameJacobian(pm, pd, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))
            for w, f in zip(self.load_split(ref), self._sole_frames, strict=True)
            if w > 0.0
        ]
        gram = sum(w * j[:, :6].T @ j[:, :6] for w, j in jacs)
        _, lam, info = dposv(gram, tau[:6])  # Σ w Jᵀ J of the supporting soles: SPD
        if info != 0:
            lam = np.linalg.solve(gram, tau[:6])
        for w, j in jacs:
            tau[6:] -= j[:, 6:].T @ (w * j[:, :6] @ lam)
        self.last = np.minimum(np.maximum(tau[self._act_v], self._lower), self._upper)
        return self.last
