"""Closed-loop diagnostics of `fapa.run` on Talos: measured vs LIP CoM state per axis.

Usage: loop_diag.py SCENE [key=value ...] (variants.py keys; out=PNG)

Logs, every tick, the LIP prediction the estimator receives, the measured CoM
state, the estimate, the feasibility margins and the support phase, and plots
the position, velocity and capture-point disagreement per axis.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import fapa.robot as fr
import fapa.run as frun
from fapa.estimator import ComEstimator

sys.path.insert(0, str(Path(__file__).parent))
import variants


def main() -> None:
    scene = sys.argv[1] if len(sys.argv) > 1 else "stairs"
    kv = dict(a.split("=", 1) for a in sys.argv[2:])
    out = kv.pop("out", str(Path(tempfile.gettempdir()) / f"loop_{scene}.png"))
    duration = variants.apply(kv)
    log: list[tuple] = []
    orig_update = ComEstimator.update

    def update(self, pred, com, vel):
        st, reset = orig_update(self, pred, com, vel)
        log.append((pred.com.copy(), pred.com_velocity.copy(), com.copy(), vel.copy(), reset))
        return st, reset

    ComEstimator.update = update  # type: ignore[method-assign]
    r = frun.run(frun.RunConfig(scene=scene, plant="talos", duration=duration), keep_ticks=True)
    s = r.summary
    print(
        scene, kv, s["outcome"], s["reason"][:120], s["t_end"], s["real_time_factor"], s["tick_ms"]
    )
    pc = np.array([x[0] for x in log])
    pv = np.array([x[1] for x in log])
    mc = np.array([x[2] for x in log])
    mv = np.array([x[3] for x in log])
    resets = np.array([x[4] for x in log])
    eta = fr.load_robot("talos").eta
    t = 0.01 * np.arange(len(log))
    margins = np.array([tk.margins for tk in r.ticks])
    single = np.array(
        [not (a.in_contact and b.in_contact) for a, b in (tk.soles for tk in r.ticks)]
    )
    fig, ax = plt.subplots(4, 3, figsize=(16, 11), sharex=True)
    for i, name in enumerate("xyz"):
        ax[0, i].plot(t, 1e3 * (mc[:, i] - pc[:, i]))
        ax[0, i].set_title(f"{name}: CoM position, measured - LIP [mm]")
        ax[1, i].plot(t, 1e3 * (mv[:, i] - pv[:, i]))
        ax[1, i].set_title(f"{name}: CoM velocity, measured - LIP [mm/s]")
        ax[2, i].plot(t, 1e3 * ((mc[:, i] - pc[:, i]) + (mv[:, i] - pv[:, i]) / eta))
        ax[2, i].set_title(f"{name}: capture point, measured - LIP [mm]")
        ax[3, i].plot(t[: len(margins)] + 0.01, 1e3 * margins[:, i])
        ax[3, i].set_title(f"{name}: feasibility margin [mm]")
        for a in ax[:, i]:
            a.fill_between(
                t[: len(single)],
                0,
                1,
                where=single,
                alpha=0.1,
                color="k",
                transform=a.get_xaxis_transform(),
            )
            for tr in t[resets]:
                a.axvline(tr, color="r", lw=0.5)
            a.grid(alpha=0.3)
    fig.suptitle(f"{scene}: {s['outcome']} {s['reason'][:100]}")
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    np.savez(
        out.replace(".png", ".npz"),
        pc=pc,
        pv=pv,
        mc=mc,
        mv=mv,
        resets=resets,
        margins=margins,
        single=single,
    )
    print("wrote", out)


if __name__ == "__main__":
    main()
