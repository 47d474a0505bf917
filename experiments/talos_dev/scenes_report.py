"""Talos on the three shipped scenes, no pushes, no adaptation: outcome, landings, tracking, timing.

Usage: scenes_report.py [--scenes empty,two-patches,stairs] [--rrd-dir DIR] [--out PREFIX]

Per scene: outcome, steps, infeasible ticks, landing error of every footstep
(measured sole at the middle of the double support after it lands, against
the plan), CoM tracking (measured CoM against the LIP reference the
controller was given), real-time factor with the rerun recording on and the
tick split. Writes PREFIX.json and PREFIX.png (per-scene CoM error and
landing errors).
"""

from __future__ import annotations

import argparse
import json
import logging
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from fapa.run import RunConfig, run


def landing_errors(result) -> list[dict]:
    plan, ticks = result.plan, result.ticks
    times = np.array([t.t for t in ticks])
    out = []
    starts = plan.start_times
    for j in range(2, len(plan.steps)):
        f = plan.steps[j]
        t_check = starts[j] + 0.5 * f.t_ds
        k = int(np.argmin(np.abs(times - t_check)))
        if abs(times[k] - t_check) > 0.011:
            break
        sole = next(s for s in ticks[k].sole_measured if s.side == f.side)
        err = sole.position - f.position
        out.append(
            {
                "j": j,
                "side": f.side,
                "xy_mm": round(1e3 * float(np.linalg.norm(err[:2])), 2),
                "z_mm": round(1e3 * float(err[2]), 2),
                "yaw_mrad": round(1e3 * float(sole.yaw - f.theta), 2),
            }
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", default="empty,two-patches,stairs")
    ap.add_argument("--rrd-dir", default=tempfile.gettempdir())
    ap.add_argument("--out", default=str(Path(tempfile.gettempdir()) / "talos_scenes"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    rows = []
    scenes = args.scenes.split(",")
    fig, ax = plt.subplots(len(scenes), 2, figsize=(14, 3.2 * len(scenes)), squeeze=False)
    for i, scene in enumerate(scenes):
        rrd = Path(args.rrd_dir) / f"talos_{scene}.rrd"
        r = run(RunConfig(scene=scene, plant="talos", rrd=rrd), keep_ticks=True)
        s = r.summary
        t = np.array([tk.t for tk in r.ticks])
        com_err = np.array([tk.com - tk.com_reference for tk in r.ticks])
        land = landing_errors(r)
        margins = np.array([tk.margins for tk in r.ticks])
        row = {
            "scene": scene,
            "outcome": s["outcome"],
            "reason": s["reason"],
            "t_end": s["t_end"],
            "steps": f"{s['steps_taken']}/{s['steps_planned']}",
            "infeasible_ticks": s["mpc"]["infeasible"],
            "landing_xy_mm_max": max(x["xy_mm"] for x in land),
            "landing_z_mm_max": max(abs(x["z_mm"]) for x in land),
            "landing_yaw_mrad_max": max(abs(x["yaw_mrad"]) for x in land),
            "com_error_mm_max": round(1e3 * float(np.linalg.norm(com_err, axis=1).max()), 2),
            "com_error_mm_rms": round(1e3 * float(np.sqrt((com_err**2).sum(axis=1).mean())), 2),
            "min_margin_mm": [round(1e3 * float(m), 1) for m in margins.min(axis=0)],
            "real_time_factor": s["real_time_factor"],
            "tick_ms": s["tick_ms"],
            "landings": land,
        }
        rows.append(row)
        print(json.dumps({k: v for k, v in row.items() if k != "landings"}), flush=True)
        for c, name in enumerate("xyz"):
            ax[i, 0].plot(t, 1e3 * com_err[:, c], label=name)
        ax[i, 0].set_title(f"{scene}: measured CoM - LIP reference [mm] ({s['outcome']})")
        ax[i, 0].legend()
        ax[i, 0].grid(alpha=0.3)
        js = [x["j"] for x in land]
        ax[i, 1].bar(np.array(js) - 0.2, [x["xy_mm"] for x in land], 0.4, label="horizontal")
        ax[i, 1].bar(np.array(js) + 0.2, [abs(x["z_mm"]) for x in land], 0.4, label="|vertical|")
        ax[i, 1].set_title(f"{scene}: landing error per footstep [mm]")
        ax[i, 1].set_xlabel("footstep")
        ax[i, 1].legend()
        ax[i, 1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out + ".png", dpi=80)
    Path(args.out + ".json").write_text(json.dumps(rows, indent=1))
    print("wrote", args.out + ".png")


if __name__ == "__main__":
    main()
