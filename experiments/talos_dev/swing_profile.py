"""Side view of a swing over a stair edge: gait-generator reference, filtered reference, measured sole.

Usage: swing_profile.py [SCENE] [T0] [T1] [OUT.png]   (default: stairs 2.4 3.0, the right foot's first step up)

Plots x–z of the toe and heel of the swinging sole (its rectangle 0.21 m long)
against the terrain profile.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import fapa.run as frun
from fapa.scene import load_scene
from fapa.sim.fullbody import FullBodyRunPlant


def main() -> None:
    scene = sys.argv[1] if len(sys.argv) > 1 else "stairs"
    t0 = float(sys.argv[2]) if len(sys.argv) > 2 else 2.4
    t1 = float(sys.argv[3]) if len(sys.argv) > 3 else 3.0
    out = (
        sys.argv[4]
        if len(sys.argv) > 4
        else str(Path(tempfile.gettempdir()) / f"swing_{scene}.png")
    )
    rows = []
    orig = FullBodyRunPlant.step
    orig_cl = None

    def step(self, command, dt):
        nonlocal orig_cl
        if orig_cl is None:
            orig_cl = self.clearance.step
            cl = self.clearance

            def cl_step(ref):
                s = orig_cl(ref)
                cl.last = s
                return s

            cl.step = cl_step
        orig(self, command, dt)
        p = self.plant
        if t0 <= p.time <= t1 and command.support != "double":
            side = "right" if command.support == "left" else "left"
            meas = p.sole_poses()[0 if side == "left" else 1].position
            rows.append(
                (
                    p.time,
                    getattr(command, side).position.copy(),
                    self.clearance.last.position.copy(),
                    meas.copy(),
                )
            )

    FullBodyRunPlant.step = step  # type: ignore[method-assign]
    r = frun.run(frun.RunConfig(scene=scene, plant="talos", duration=t1 + 0.05))
    print(r.summary["outcome"])
    loop = np.array([x[1] for x in rows])
    filt = np.array([x[2] for x in rows])
    meas = np.array([x[3] for x in rows])
    fig, ax = plt.subplots(figsize=(11, 4.5))
    half = 0.105
    xs = np.linspace(loop[:, 0].min() - 0.15, loop[:, 0].max() + 0.15, 800)
    blocks = load_scene(scene).blocks
    y = float(loop[0, 1])
    h = [
        max(
            [b.z for b in blocks if abs(x - b.x) <= b.lx / 2 and abs(y - b.y) <= b.ly / 2]
            or [np.nan]
        )
        for x in xs
    ]
    ax.fill_between(xs, -0.02, h, color="tan", alpha=0.6, label="terrain")
    for arr, name, style in (
        (loop, "gait generator reference", "--"),
        (filt, "reference after SwingClearance", "-"),
        (meas, "measured sole", ":"),
    ):
        ax.plot(arr[:, 0] + half, arr[:, 2], style, label=f"toe, {name}")
        ax.plot(arr[:, 0] - half, arr[:, 2], style, alpha=0.5, label=f"heel, {name}")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("sole height [m]")
    ax.set_title(f"{scene}: swing of t = {t0:.2f}–{t1:.2f} s, side view")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    print("wrote", out)


if __name__ == "__main__":
    main()
