"""The robot's own model evaluated at measured joints: soles and CoM relative to the base.

The estimator knows the robot's kinematic and inertial model (the MuJoCo
model the robot is built from) and evaluates it on a private ``MjData`` at the
encoder readings, the estimated base orientation and the gyro; the base
translation is left at zero, so every quantity is relative to the base in
world-aligned axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from fapa.errors import RobotError


@dataclass(frozen=True)
class BodyKinematics:
    """Soles and CoM relative to the base, world-aligned axes.

    Attributes:
        soles: (2, 3) sole positions minus the base position (left, right) [m].
        sole_velocities: (2, 3) sole velocities if the base did not translate [m/s].
        sole_rotations: (2, 3, 3) sole rotation matrices in the world.
        sole_angular_velocities: (2, 3) sole angular velocities in the world [rad/s].
        com: CoM minus the base position [m], (3,).
        com_velocity: CoM velocity if the base did not translate [m/s], (3,).
    """

    soles: np.ndarray
    sole_velocities: np.ndarray
    sole_rotations: np.ndarray
    sole_angular_velocities: np.ndarray
    com: np.ndarray
    com_velocity: np.ndarray


def _offset(model: mujoco.MjModel, sole: str, ft: str) -> np.ndarray:
    """Position [m] of site ``ft`` in the frame of site ``sole`` (same body, same axes)."""
    a, b = model.site(sole), model.site(ft)
    same_axes = np.allclose(model.site_quat[a.id], model.site_quat[b.id])
    if model.site_bodyid[a.id] != model.site_bodyid[b.id] or not same_axes:
        raise RobotError(f"force/torque site {ft!r} must sit on the body of {sole!r}, unturned")
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, model.site_quat[a.id])
    return rot.reshape(3, 3).T @ (model.site_pos[b.id] - model.site_pos[a.id])


class RobotKinematics:
    """Evaluates the robot model at measured joints.

    Args:
        model: the robot's MuJoCo model (its own copy of the robot description).
        sole_sites: names of the (left, right) sole sites (the sole rectangles' centres).
        wrench_sites: names of the (left, right) force/torque sensor sites, each on
            its sole's body with the sole site's axes.

    Raises:
        RobotError: a force/torque site on another body or turned from its sole site.
    """

    def __init__(
        self, model: mujoco.MjModel, sole_sites: tuple[str, str], wrench_sites: tuple[str, str]
    ) -> None:
        self.model = model
        # a private evaluation buffer of the robot model (never the simulation's state)
        self._eval = mujoco.MjData(model)
        free = int(np.nonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)[0][0])
        self._fq = int(model.jnt_qposadr[free])
        self._fv = int(model.jnt_dofadr[free])
        self.joint_q = model.jnt_qposadr[model.actuator_trnid[:, 0]]
        """qpos addresses of the actuated joints (the encoders' order)."""
        self.joint_v = model.jnt_dofadr[model.actuator_trnid[:, 0]]
        """qvel addresses of the actuated joints."""
        self._sites = [model.site(s).id for s in sole_sites]
        self.wrench_offsets = np.array(
            [_offset(model, sole, ft) for sole, ft in zip(sole_sites, wrench_sites, strict=True)]
        )
        """(2, 3) each force/torque site's position in its sole site's frame [m]."""
        self._base = int(model.jnt_bodyid[free])
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def configuration(self, position: np.ndarray, quat: np.ndarray, q: np.ndarray) -> np.ndarray:
        """A full qpos from a base pose (position [m], quaternion w, x, y, z) and joints [rad]."""
        qpos = self.model.qpos0.copy()
        qpos[self._fq : self._fq + 3] = position
        qpos[self._fq + 3 : self._fq + 7] = quat
        qpos[self.joint_q] = q
        return qpos

    def velocity(self, linear: np.ndarray, angular: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """A full qvel: base linear (world) [m/s], angular (base frame) [rad/s], joints [rad/s]."""
        qvel = np.zeros(self.model.nv)
        qvel[self._fv : self._fv + 3] = linear
        qvel[self._fv + 3 : self._fv + 6] = angular
        qvel[self.joint_v] = dq
        return qvel

    def evaluate(
        self, quat: np.ndarray, q: np.ndarray, gyro: np.ndarray, dq: np.ndarray
    ) -> BodyKinematics:
        """Soles and CoM relative to the base at orientation ``quat`` and joints ``q``, ``dq``."""
        model, ev = self.model, self._eval
        ev.qpos[:] = self.configuration(np.zeros(3), quat, q)
        qvel = self.velocity(np.zeros(3), gyro, dq)
        mujoco.mj_kinematics(model, ev)
        mujoco.mj_comPos(model, ev)
        soles = np.empty((2, 3))
        vels = np.empty((2, 3))
        rots = np.empty((2, 3, 3))
        omegas = np.empty((2, 3))
        for i, site in enumerate(self._sites):
            mujoco.mj_jacSite(model, ev, self._jacp, self._jacr, site)
            soles[i] = ev.site_xpos[site]
            vels[i] = self._jacp @ qvel
            omegas[i] = self._jacr @ qvel
            rots[i] = ev.site_xmat[site].reshape(3, 3)
        mujoco.mj_jacSubtreeCom(model, ev, self._jacp, self._base)
        return BodyKinematics(
            soles=soles,
            sole_velocities=vels,
            sole_rotations=rots,
            sole_angular_velocities=omegas,
            com=ev.subtree_com[self._base].copy(),
            com_velocity=self._jacp @ qvel,
        )
