"""Scripted walk of the full-body Talos in MuJoCo: landing errors, timing, frames."""

from __future__ import annotations

import tempfile
import argparse
import copy
import dataclasses
import logging
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from fapa.kinematics import SoleReference, WholeBodyGains
from fapa.robot import load_robot
from fapa.sim.fullbody import FullBodyPlant

from walkref import ScriptedWalk, Step


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--length", type=float, default=0.15)
    ap.add_argument("--width", type=float, default=0.2)
    ap.add_argument("--tds", type=float, default=0.4)
    ap.add_argument("--tss", type=float, default=0.7)
    ap.add_argument("--gains", default="")
    ap.add_argument("--servo", default="")
    ap.add_argument("--frames", default="")
    ap.add_argument("--plot", default="")
    args = ap.parse_args()
    robot = load_robot("talos")
    if args.servo:
        extra = copy.deepcopy(robot.extra)
        kw = dict(kv.split("=") for kv in args.servo.split(","))
        for k, v in kw.items():
            if k == "dt":
                extra["model"]["timestep"] = float(v)
            else:
                grp, key = k.split(".")
                extra["model"]["servo"][int(grp)][key] = float(v)
        robot = dataclasses.replace(robot, extra=extra)
    gains = WholeBodyGains()
    if args.gains:
        kw = dict(kv.split("=") for kv in args.gains.split(","))
        gains = dataclasses.replace(gains, **{k: float(v) for k, v in kw.items()})
    w = args.width / 2
    left0 = np.array([0.0, w, 0.0])
    right0 = np.array([0.0, -w, 0.0])
    plant = FullBodyPlant(robot, SoleReference(left0), SoleReference(right0), gains=gains)
    c0, _ = plant.measured_com()
    steps = []
    x = 0.0
    for i in range(args.steps):
        side = "right" if i % 2 == 0 else "left"
        x += args.length if i < args.steps - 1 else 0.0
        if i == args.steps - 1:
            x = steps[-1].target[0]
        steps.append(Step(side, np.array([x, -w if side == "right" else w, 0.0])))
    walk = ScriptedWalk(
        left0,
        right0,
        steps,
        c0,
        robot.com_height,
        t_ds=args.tds,
        t_ss=args.tss,
        swing_height=robot.swing_height,
    )
    log_rows = []
    landings = []
    prev_support = "double"
    landing_due = None
    step_i = 0
    frames = []
    tilts = []
    renderer = None
    if args.frames:
        from render import frame, make_renderer

        renderer = make_renderer(plant.model, 480, 480)
    n = int(walk.T / 0.01)
    for k in range(n):
        t = plant.time
        ref = walk.reference(t)
        plant.step(ref)
        c, v = plant.measured_com()
        lp, rp = plant.sole_poses()
        lf, rf = plant.contact_forces()
        log_rows.append(
            [
                plant.time,
                *c,
                *v,
                *ref.com,
                *lp.position,
                *rp.position,
                *ref.left.position,
                *ref.right.position,
                lf.force[2],
                rf.force[2],
            ]
        )
        if prev_support != "double" and ref.support == "double":
            pass
        if prev_support in ("left", "right") and ref.support == "double":
            landing_due = plant.time + 0.5 * args.tds
        if landing_due is not None and plant.time >= landing_due:
            landing_due = None
            st = steps[step_i]
            step_i += 1
            pose = lp if st.side == "left" else rp
            e = pose.position - st.target
            landings.append((st.side, np.linalg.norm(e[:2]), pose.yaw - st.yaw, pose.tilt))
            print(
                f"landing {step_i} {st.side}: xy err {np.linalg.norm(e[:2]) * 100:.2f} cm ({e[0] * 100:.1f}, {e[1] * 100:.1f}) z {e[2] * 100:.2f} cm yaw {pose.yaw - st.yaw:+.3f} tilt {pose.tilt:.3f} | com err {(ref.com - c).round(3)}"
            )
        prev_support = ref.support
        if renderer is not None and k % 20 == 0:
            frames.append(frame(renderer, plant.data, azimuth=150, distance=3.0))
        frc = plant.data.actuator_force
        lim = plant.model.jnt_actfrcrange[plant.model.actuator_trnid[:, 0], 1]
        sat = np.abs(frc) / lim
        if k == 0:
            satmax = sat.copy()
        satmax = np.maximum(satmax, sat)
        tilts.append((plant.time, lp.tilt, rp.tilt, ref.support))
        reason = plant.fall_reason()
        if reason:
            print(f"FALL at t={plant.time:.2f}: {reason}")
            break
    # landing errors at the end of the following double support (foot settled)
    lp, rp = plant.sole_poses()
    print("final sole poses", lp.position.round(4), rp.position.round(4))
    errs = []
    # evaluate at the end: each foot vs its last target
    for side, pose in (("left", lp), ("right", rp)):
        tgt = walk.final[side][0]
        errs.append((side, np.linalg.norm(pose.position[:2] - tgt[:2]), pose.yaw, pose.tilt))
    print("final errors", errs)
    names = [plant.model.actuator(a).name for a in range(plant.model.nu)]
    print("saturation", {n: round(float(v), 2) for n, v in zip(names, satmax) if v > 0.5})
    tl = np.array([(a, b, c) for a, b, c, _ in tilts])
    print(
        "max stance tilt",
        [
            (round(a, 2), round(b, 3), round(c, 3), d)
            for a, b, c, d in tilts
            if (d == "left" and b > 0.02) or (d == "right" and c > 0.02)
        ][:10],
    )
    arr = np.array(log_rows)
    np.save(Path(tempfile.gettempdir()) / "walk_log.npy", arr)
    tm = plant.timing()
    print(
        f"ticks {tm.ticks} ik {tm.ik / tm.ticks * 1e3:.3f} ms physics {tm.physics / tm.ticks * 1e3:.3f} ms "
        f"meas {tm.measurement / tm.ticks * 1e3:.3f} ms RTF {tm.real_time_factor:.2f} warnings {plant.mujoco_warnings}"
    )
    if frames:
        from render import save_png

        for i in range(0, len(frames), 6):
            save_png(f"{args.frames}_{i // 6:02d}.png", frames[i : i + 6])
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(4, 1, figsize=(10, 12))
        t = arr[:, 0]
        ax[0].plot(t, arr[:, 1], label="com x")
        ax[0].plot(t, arr[:, 7], "--", label="ref x")
        ax[0].plot(t, arr[:, 10], label="left x")
        ax[0].plot(t, arr[:, 13], label="right x")
        ax[0].legend()
        ax[1].plot(t, arr[:, 2], label="com y")
        ax[1].plot(t, arr[:, 8], "--", label="ref y")
        ax[1].legend()
        ax[2].plot(t, arr[:, 12], label="left z")
        ax[2].plot(t, arr[:, 15], label="right z")
        ax[2].plot(t, arr[:, 18], "--", label="ref left z")
        ax[2].plot(t, arr[:, 21], "--", label="ref right z")
        ax[2].legend()
        ax[3].plot(t, arr[:, 22], label="Fz left")
        ax[3].plot(t, arr[:, 23], label="Fz right")
        ax[3].legend()
        fig.savefig(args.plot)


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main()
