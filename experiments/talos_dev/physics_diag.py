"""Why the measured CoM leaves the LIP: a `fapa.run` on Talos with the plant instrumented.

Usage: physics_diag.py SCENE [key=value ...] (see variants.py; out=PNG)

Per tick, after the physics: the measured CoM and the CoM of the servo targets
(joints at q_desired, base measured) against the LIP reference; the centre of
pressure of the sole contacts against the LIP ZMP; the stance-sole tilt; the
servo deflection (q_desired - q) of the legs; saturated actuators.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import mujoco
import numpy as np

import fapa.run as frun

sys.path.insert(0, str(Path(__file__).parent))
from fapa.sim.fullbody import FullBodyRunPlant

import variants


def cop(plant):
    m, d = plant.model, plant.data
    f6 = np.zeros(6)
    tot, acc = 0.0, np.zeros(2)
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f6)
        fz = (c.frame.reshape(3, 3).T @ f6[:3])[2]
        tot += abs(fz)
        acc += abs(fz) * c.pos[:2]
    return (acc / tot if tot > 1 else np.full(2, np.nan)), tot


def main() -> None:
    scene = sys.argv[1] if len(sys.argv) > 1 else "stairs"
    kv = dict(a.split("=", 1) for a in sys.argv[2:])
    out = kv.pop("out", str(Path(tempfile.gettempdir()) / f"phys_{scene}.png"))
    duration = variants.apply(kv)
    rows = []
    orig_step = FullBodyRunPlant.step

    def step(self, command, dt):
        p = self.plant
        q0 = p.data.qpos.copy()
        orig_step(self, command, dt)
        sol = p.last_solution
        # IK residual: CoM velocity the IK delivers vs the one it was asked for
        jac = np.zeros((3, p.model.nv))
        ctl = p.controller
        ctl.configuration.update(q0)
        mujoco.mj_jacSubtreeCom(p.model, ctl.configuration.data, jac, 1)
        stance_site = p._left_site if command.support in ("double", "left") else p._right_site
        jsp, jsr = np.zeros((3, p.model.nv)), np.zeros((3, p.model.nv))
        mujoco.mj_jacSite(p.model, ctl.configuration.data, jsp, jsr, stance_site)
        stance_ik = np.concatenate([jsp @ sol.velocity, jsr @ sol.velocity])
        asked = command.com_reference.com_velocity + ctl.gains.com * sol.com_error
        ik_res = jac @ sol.velocity - asked
        # rigid-servo CoM: joints at their targets, chain hung from the measured stance sole
        stance = "left" if command.support in ("double", "left") else "right"
        site = p._left_site if stance == "left" else p._right_site
        qk = p.data.qpos.copy()
        qk[p._act_q] = p.q_desired[p._act_q]
        dk = mujoco.MjData(p.model) if not hasattr(self, "_dk") else self._dk
        self._dk = dk
        dk.qpos[:] = qk
        mujoco.mj_kinematics(p.model, dk)
        mujoco.mj_comPos(p.model, dk)
        r_meas = p.data.site_xmat[site].reshape(3, 3)
        r_k = dk.site_xmat[site].reshape(3, 3)
        rot = r_meas @ r_k.T
        ck = p.data.site_xpos[site] + rot @ (dk.subtree_com[1] - dk.site_xpos[site])
        c, v = p.measured_com()
        q = p.data.qpos.copy()
        q[p._act_q] = p.q_desired[p._act_q]
        cd, _ = p.pinocchio.com(q, np.zeros(p.model.nv))
        cp, fz = cop(p)
        # CoM velocity error, stance sole as the anchor: CoM vel = A v_sole + B qdot_joints
        m_, d_ = p.model, p.data
        jm = np.zeros((3, m_.nv))
        mujoco.mj_jacSubtreeCom(m_, d_, jm, 1)
        jp, jr = np.zeros((3, m_.nv)), np.zeros((3, m_.nv))
        mujoco.mj_jacSite(m_, d_, jp, jr, stance_site)
        js = np.vstack([jp, jr])
        free = slice(0, 6)
        jsb_inv = np.linalg.inv(js[:, free])
        a_mat = jm[:, free] @ jsb_inv
        b_mat = jm[:, 6:] - a_mat @ js[:, 6:]
        dq = d_.qvel - p.qdot_desired
        dsole = js @ d_.qvel - stance_ik
        names = [m_.joint(j).name for j in range(m_.njnt)]
        sw_side = {"left": "right", "right": "left"}.get(command.support, "none")
        groups = {
            "stance leg": np.zeros(m_.nv - 6, bool),
            "swing leg": np.zeros(m_.nv - 6, bool),
            "upper": np.zeros(m_.nv - 6, bool),
        }
        for j, nm in enumerate(names):
            if m_.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                continue
            adr = m_.jnt_dofadr[j] - 6
            key = (
                "swing leg"
                if nm.startswith(f"leg_{sw_side}_")
                else "stance leg"
                if nm.startswith("leg_")
                else "upper"
            )
            groups[key][adr] = True
        verr = {k: b_mat[:, msk] @ dq[6:][msk] for k, msk in groups.items()}
        verr["sole twist"] = a_mat @ dsole
        import pinocchio as pin

        pq, pv = p.pinocchio.to_pinocchio(p.data.qpos, p.data.qvel)
        pin.computeCentroidalMomentum(p.pinocchio.model, p.pinocchio.data, pq, pv)
        ang = np.array(p.pinocchio.data.hg.angular)
        left, right = p.sole_poses()
        sup = command.support
        tilt = {"left": left.tilt, "right": right.tilt, "double": max(left.tilt, right.tilt)}[sup]
        legs = [i for i in range(p.model.nu) if p.model.actuator(i).name.startswith("leg_")]
        defl = (p.q_desired[p._act_q] - p.data.qpos[p._act_q])[legs]
        frc = p.data.actuator_force
        lim = p.model.actuator_forcerange[:, 1]
        sat = int(np.sum(np.abs(frc) > 0.98 * lim))
        rows.append(
            dict(
                ref=command.com_reference.com.copy(),
                vref=command.com_reference.com_velocity.copy(),
                zmp=command.com_reference.zmp.copy(),
                c=c,
                v=v,
                cd=cd,
                ck=ck,
                ik_res=ik_res,
                stance_ik=stance_ik,
                cop=cp,
                verr=np.array(
                    [verr[k] for k in ("stance leg", "swing leg", "upper", "sole twist")]
                ),
                ang=ang,
                fz=fz,
                tilt=tilt,
                defl=np.abs(defl).max(),
                sat=sat,
                single=sup != "double",
            )
        )

    FullBodyRunPlant.step = step  # type: ignore[method-assign]
    r = frun.run(frun.RunConfig(scene=scene, plant="talos", duration=duration))
    s = r.summary
    print(s["outcome"], s["reason"][:140], s["t_end"])
    g = {k: np.array([row[k] for row in rows]) for k in rows[0]}
    t = 0.01 * (1 + np.arange(len(rows)))
    fig, ax = plt.subplots(4, 3, figsize=(16, 12), sharex=True)
    for i, n in enumerate("xyz"):
        ax[0, i].plot(t, 1e3 * (g["c"][:, i] - g["ref"][:, i]), label="measured")
        ax[0, i].plot(
            t, 1e3 * (g["ck"][:, i] - g["ref"][:, i]), label="joints at targets, from stance sole"
        )
        ax[0, i].set_title(f"{n}: CoM - LIP reference [mm]")
        ax[0, i].legend()
        ax[1, i].plot(t, 1e3 * (g["v"][:, i] - g["vref"][:, i]), label="measured")
        ax[1, i].plot(t, 1e3 * g["ik_res"][:, i], label="IK residual")
        ax[1, i].legend()
        ax[1, i].set_title(f"{n}: CoM velocity - LIP [mm/s]")
    mg = 9.81 * r_mass()
    ldot = np.gradient(g["ang"], 0.01, axis=0)
    lcop = np.stack([-ldot[:, 1] / mg, ldot[:, 0] / mg], axis=1)
    for i in range(2):
        ax[2, i].plot(t, 1e3 * (g["cop"][:, i] - g["zmp"][:, i]), label="CoP - LIP ZMP")
        ax[2, i].plot(t, 1e3 * lcop[:, i], label="angular momentum share")
        ax[2, i].legend()
        ax[2, i].set_title(f"{'xy'[i]}: CoP - LIP ZMP [mm]")
    ax[2, 2].plot(t, g["fz"] / (9.81 * r_mass()))
    ax[2, 2].set_title("total normal force / weight")
    ax[3, 0].plot(t, 1e3 * g["stance_ik"][:, :3], label=["vx", "vy", "vz"])
    ax[3, 0].plot(t, 1e3 * 0.85 * g["stance_ik"][:, 3:5], "--", label=["wx*0.85m", "wy*0.85m"])
    ax[3, 0].set_title("stance sole velocity in the IK solution [mm/s]")
    ax[3, 0].legend(fontsize=7)
    ax[3, 1].plot(t, 1e3 * g["defl"])
    ax[3, 1].set_title("max leg servo deflection [mrad]")
    for j, k in enumerate(("stance leg", "swing leg", "upper", "sole twist")):
        ax[3, 2].plot(t, 1e3 * g["verr"][:, j, 0], label=k)
    ax[3, 2].set_title("x CoM velocity error by joint group [mm/s]")
    ax[3, 2].legend(fontsize=7)
    for a in ax.ravel():
        a.fill_between(
            t, 0, 1, where=g["single"], alpha=0.1, color="k", transform=a.get_xaxis_transform()
        )
        a.grid(alpha=0.3)
    fig.suptitle(f"{scene}: {s['outcome']} {s['reason'][:100]}")
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    print("wrote", out)


def r_mass() -> float:
    from fapa.robot import load_robot

    return load_robot("talos").mass


if __name__ == "__main__":
    main()
