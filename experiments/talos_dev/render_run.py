"""Frames of a closed-loop Talos run (`fapa.run`), side view, offscreen (MUJOCO_GL=egl).

Usage: render_run.py SCENE T0 T1 [N] [OUT.png]

Renders N frames evenly spaced in [T0, T1] with the collision soles shown.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import fapa.run as frun
from fapa.sim.fullbody import FullBodyRunPlant

from render import frame, make_renderer, save_png


def main() -> None:
    scene, t0, t1 = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    n = int(sys.argv[4]) if len(sys.argv) > 4 else 6
    out = (
        sys.argv[5] if len(sys.argv) > 5 else str(Path(tempfile.gettempdir()) / f"run_{scene}.png")
    )
    times = list(np.linspace(t0, t1, n))
    frames = []
    state: dict = {"az": float(sys.argv[6]) if len(sys.argv) > 6 else 90.0, "dz": 0.7, "dist": 1.3}
    orig = FullBodyRunPlant.step

    def step(self, command, dt):
        orig(self, command, dt)
        p = self.plant
        if "r" not in state:
            state["r"] = make_renderer(p.model, 420, 480)
        while times and p.time >= times[0] - 1e-9:
            times.pop(0)
            com, _ = p.measured_com()
            frames.append(
                frame(
                    state["r"],
                    p.data,
                    lookat=com - [0, 0, float(state.get("dz", 0.45))],
                    azimuth=float(state.get("az", 90.0)),
                    elevation=-3.0,
                    distance=float(state.get("dist", 2.6)),
                    show_collision=True,
                )
            )

    FullBodyRunPlant.step = step  # type: ignore[method-assign]
    r = frun.run(frun.RunConfig(scene=scene, plant="talos", duration=t1 + 0.02))
    print(r.summary["outcome"], r.summary["reason"])
    save_png(out, frames)
    print("wrote", out)


if __name__ == "__main__":
    main()
