"""Snapshots of the default run (Talos, stairs, V-FAPA, two pushes), rendered offscreen.

    MUJOCO_GL=egl python experiments/talos/render_default_run.py [OUT.png]

Renders the MuJoCo scene at a few instants of the closed-loop run and writes
them side by side (the README's picture).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from fapa.cli import DEFAULT_ADAPT, DEFAULT_PLANT, DEFAULT_PUSHES, DEFAULT_SCENE
from fapa.run import RunConfig, run
from fapa.sim.fullbody_run import FullBodyRunPlant
from fapa.sim.push import parse_push

TIMES = [1.0, 4.52, 7.0, 8.55, 12.0, 15.0]


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent / "default_run.png"
    times = list(TIMES)
    frames: list[np.ndarray] = []
    renderer: list[mujoco.Renderer] = []
    original = FullBodyRunPlant.step

    def step(self: FullBodyRunPlant, command, dt):  # type: ignore[no-untyped-def]
        original(self, command, dt)
        p = self.plant
        if not renderer:
            p.model.vis.global_.offwidth = 400
            p.model.vis.global_.offheight = 520
            renderer.append(mujoco.Renderer(p.model, 520, 400))
        while times and p.time >= times[0] - 1e-9:
            times.pop(0)
            com, _ = p.measured_com()
            cam = mujoco.MjvCamera()
            cam.lookat[:] = com - [0, 0, 0.15]
            cam.azimuth, cam.elevation, cam.distance = 115.0, -14.0, 3.6
            renderer[0].update_scene(p.data, cam)
            frames.append(renderer[0].render().copy())

    FullBodyRunPlant.step = step  # type: ignore[method-assign]
    cfg = RunConfig(
        scene=DEFAULT_SCENE,
        plant=DEFAULT_PLANT,
        adapt=DEFAULT_ADAPT,
        pushes=tuple(parse_push(p) for p in DEFAULT_PUSHES),
    )
    s = run(cfg).summary
    print(s["outcome"], s["t_end"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(frames), figsize=(2.2 * len(frames), 3.1))
    for ax, img, t in zip(axes, frames, TIMES, strict=False):
        ax.imshow(img)
        ax.set_axis_off()
        label = f"t = {t:.1f} s" + (
            " (push)" if any(abs(t - parse_push(p).t) < 0.1 for p in DEFAULT_PUSHES) else ""
        )
        ax.set_title(label, fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    print("wrote", out)


if __name__ == "__main__":
    main()
