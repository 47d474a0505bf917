"""Try plant/controller/estimator variants on the closed loop (`fapa.run`, Talos, no pushes).

Usage: variants.py SCENE[,SCENE...] [key=value ...]

keys: solref (sole/terrain contact time constant [s]), timestep (physics step [s]),
ankle=KP,KV (ankle servo gains), hold=F (the swing sole first rises for the fraction F
of the single support when the step changes height: the change proposed for
fapa/swing.py), gain, thr (estimator), duration, and any WholeBodyGains field
(e.g. com_weight=100).
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np

import fapa.kinematics as fk
import fapa.robot as fr
import fapa.run as frun
import fapa.sim.mjcf as mjcf


def apply(kv: dict[str, str]) -> float | None:
    """Patch the build/controller/estimator per ``kv``; returns the duration asked for."""
    kv = dict(kv)
    solref = kv.pop("solref", None)
    hold = float(kv.pop("hold", 0.0))
    if hold > 0:
        import fapa.swing as fs

        orig_swing = fs.swing_step

        def swing_step(current, lift_off_z, target, target_yaw, height, elapsed, duration, dt):
            new = orig_swing(current, lift_off_z, target, target_yaw, height, elapsed, duration, dt)
            if abs(float(target[2]) - lift_off_z) > 1e-6:
                if elapsed + dt <= hold * duration:
                    pos = new.position.copy()
                    pos[:2] = current.position[:2]
                    vel = new.velocity.copy()
                    vel[:2] = 0.0
                    acc = new.acceleration.copy()
                    acc[:2] = 0.0
                    return fs.SwingState(pos, vel, acc, current.yaw, 0.0, 0.0)
            return new

        frun.swing_step = swing_step  # type: ignore[assignment]
    est = {k: float(kv.pop(k)) for k in ("gain", "thr") if k in kv}
    duration = float(kv.pop("duration")) if "duration" in kv else None
    timestep = kv.pop("timestep", None)
    ankle = kv.pop("ankle", None)  # "kp,kv" of the ankle servos
    gains = {k: float(v) for k, v in kv.items()}
    if solref is not None or timestep is not None or ankle is not None:
        orig_build = mjcf.build_model

        def build(*a, **k):
            m = orig_build(*a, **k)
            if timestep is not None:
                m.opt.timestep = float(timestep)
            if ankle is not None:
                akp, akv = (float(x) for x in ankle.split(","))
                for i in range(m.nu):
                    if m.actuator(i).name.endswith(("_5_joint", "_6_joint")) and m.actuator(
                        i
                    ).name.startswith("leg_"):
                        m.actuator_gainprm[i, 0] = akp
                        m.actuator_biasprm[i, 1] = -akp
                        m.actuator_biasprm[i, 2] = -akv
            if solref is None:
                return m
            for name in (mjcf.LEFT_SOLE_GEOM, mjcf.RIGHT_SOLE_GEOM):
                m.geom_solref[m.geom(name).id] = (float(solref), 1.0)
            for g in range(m.ngeom):
                if m.geom_bodyid[g] == 0:
                    m.geom_solref[g] = (float(solref), 1.0)
            return m

        mjcf.build_model = build  # type: ignore[assignment]
        import fapa.sim.fullbody as ffb

        ffb.mjcf.build_model = build  # type: ignore[attr-defined]
    if gains:
        base = fk.WholeBodyGains()
        new = dataclasses.replace(base, **gains)
        orig_init = fk.WholeBodyController.__init__

        def init(self, model, robot, g=None, solver="daqp"):
            orig_init(self, model, robot, new if g is None else g, solver)

        fk.WholeBodyController.__init__ = init  # type: ignore[method-assign]
    orig_load = fr.load_robot

    def load(name):
        r = orig_load(name)
        e = dict(r.extra.get("estimator", {}))
        if "gain" in est:
            e["gain"] = est["gain"]
        if "thr" in est:
            e["reset_threshold"] = est["thr"]
        r.extra["estimator"] = e
        return r

    frun.load_robot = load  # type: ignore[assignment]
    return duration


def main() -> None:
    scenes = sys.argv[1].split(",")
    duration = apply(dict(a.split("=", 1) for a in sys.argv[2:]))
    for scene in scenes:
        r = frun.run(frun.RunConfig(scene=scene, plant="talos", duration=duration), keep_ticks=True)
        s = r.summary
        margins = np.array([t.margins for t in r.ticks])
        cerr = max((t.tracking_error.get("com", 0.0) for t in r.ticks), default=0.0)
        print(
            f"{scene:12s} {s['outcome']:10s} t={s['t_end']:6.2f} steps {s['steps_taken']}/{s['steps_planned']} "
            f"min margin {np.round(1e3 * margins.min(axis=0), 1)} mm  com err {1e3 * cerr:.1f} mm  rtf {s['real_time_factor']}  {s['reason'][:90]}",
            flush=True,
        )


if __name__ == "__main__":
    main()
