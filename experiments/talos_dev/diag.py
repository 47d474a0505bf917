"""Walk diagnostics: CoP vs sole, tilts, CoM error, base pitch/roll (plots to a PNG)."""

from __future__ import annotations

import tempfile
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from fapa.kinematics import SoleReference
from fapa.robot import load_robot
from fapa.sim.fullbody import FullBodyPlant

from walkref import ScriptedWalk, Step


def cop(plant):
    """Overall centre of pressure from all sole contacts (world xy) and total normal force."""
    m, d = plant.model, plant.data
    f6 = np.zeros(6)
    tot = 0.0
    acc = np.zeros(2)
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f6)
        fz = (c.frame.reshape(3, 3).T @ f6[:3])[2]
        tot += abs(fz)
        acc += abs(fz) * c.pos[:2]
    return (acc / tot if tot > 1 else np.full(2, np.nan)), tot


class ClosedLoop:
    """An MPC stand-in: a LIP reference state driven by DCM tracking of the plan,
    corrected toward the measured CoM position/velocity with gains lc, lv per tick."""

    def __init__(self, walk, c0, k_dcm=2.0, lc=1.0, lv=1.0, desired=False):
        self.walk, self.k, self.lc, self.lv, self.desired = walk, k_dcm, lc, lv, desired
        self.c = np.asarray(c0, float)[:2].copy()
        self.v = np.zeros(2)

    def __call__(self, ref, plant, dt=0.01):
        from fapa.kinematics import WholeBodyReference

        walk, eta = self.walk, self.walk.eta
        if self.desired:
            q = plant.data.qpos.copy()
            v = plant.data.qvel.copy()
            q[plant._act_q] = plant.q_desired[plant._act_q]
            v[plant._act_v] = plant.qdot_desired[plant._act_v]
            cm, vm = plant.pinocchio.com(q, v)
        else:
            cm, vm = plant.measured_com()
        self.c += self.lc * (cm[:2] - self.c)
        self.v += self.lv * (vm[:2] - self.v)
        k = min(int(round(plant.time / walk.dt)), len(walk.ts) - 1)
        xi = self.c + self.v / eta
        zmp = walk.zmp[k] + (1.0 + self.k / eta) * (xi - walk.xu[k])
        acc = eta**2 * (self.c - zmp)
        com = ref.com.copy()
        vel = ref.com_velocity.copy()
        com[:2] = self.c
        vel[:2] = self.v + acc * dt
        # advance the internal state to the next tick
        self.c = self.c + self.v * dt + 0.5 * acc * dt**2
        self.v = self.v + acc * dt
        return WholeBodyReference(
            com=com, com_velocity=vel, left=ref.left, right=ref.right, support=ref.support
        )


def run(
    gains=None,
    robot=None,
    nsteps=6,
    length=0.15,
    width=0.2,
    tds=0.4,
    tss=0.7,
    out=str(Path(tempfile.gettempdir()) / "diag.png"),
    quiet=False,
    closed=0.0,
    lc=1.0,
    lv=1.0,
    desired=0,
):
    robot = robot or load_robot("talos")
    w = width / 2
    left0 = np.array([0.0, w, 0.0])
    right0 = np.array([0.0, -w, 0.0])
    plant = FullBodyPlant(robot, SoleReference(left0), SoleReference(right0), gains=gains)
    c0, _ = plant.measured_com()
    steps = []
    x = 0.0
    for i in range(nsteps):
        side = "right" if i % 2 == 0 else "left"
        if i < nsteps - 1:
            x += length
        steps.append(Step(side, np.array([x, -w if side == "right" else w, 0.0])))
    walk = ScriptedWalk(
        left0,
        right0,
        steps,
        c0,
        robot.com_height,
        t_ds=tds,
        t_ss=tss,
        swing_height=robot.swing_height,
    )
    rows = []
    fall = None
    cl = ClosedLoop(walk, c0, closed, lc, lv, bool(desired)) if closed else None
    for k in range(int(walk.T / 0.01)):
        ref = walk.reference(plant.time)
        if cl is not None:
            ref = cl(ref, plant)
        plant.step(ref)
        c, v = plant.measured_com()
        lp, rp = plant.sole_poses()
        p, tot = cop(plant)
        bq = plant.base_pose()[1]
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, bq)
        rot = rot.reshape(3, 3)
        pitch = math.atan2(-rot[2, 0], rot[2, 2])
        roll = math.atan2(rot[2, 1], rot[2, 2])
        zmp = walk.zmp[min(int(round(plant.time / walk.dt)), len(walk.zmp) - 1)]
        rows.append(
            [
                plant.time,
                *(ref.com - c),
                *p,
                *zmp,
                lp.tilt,
                rp.tilt,
                pitch,
                roll,
                tot,
                *c[:2],
                *ref.com[:2],
            ]
        )
        fall = plant.fall_reason()
        if fall:
            break
    a = np.array(rows)
    if out:
        fig, ax = plt.subplots(4, 1, figsize=(11, 13), sharex=True)
        t = a[:, 0]
        ax[0].plot(t, a[:, 1], label="com err x")
        ax[0].plot(t, a[:, 2], label="com err y")
        ax[0].plot(t, a[:, 3], label="com err z")
        ax[0].legend()
        ax[0].grid()
        ax[1].plot(t, a[:, 4], label="cop x")
        ax[1].plot(t, a[:, 6], "--", label="zmp ref x")
        ax[1].plot(t, a[:, 14], label="com x")
        ax[1].legend()
        ax[1].grid()
        ax[2].plot(t, a[:, 5], label="cop y")
        ax[2].plot(t, a[:, 7], "--", label="zmp ref y")
        ax[2].plot(t, a[:, 15], label="com y")
        ax[2].legend()
        ax[2].grid()
        ax[3].plot(t, a[:, 8], label="tilt L")
        ax[3].plot(t, a[:, 9], label="tilt R")
        ax[3].plot(t, a[:, 10], label="base pitch")
        ax[3].plot(t, a[:, 11], label="base roll")
        ax[3].legend()
        ax[3].grid()
        fig.savefig(out)
    if not quiet:
        print("fall", fall, "t", plant.time)
    return a, fall, plant


if __name__ == "__main__":
    run()
