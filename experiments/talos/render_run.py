"""Snapshots of a Talos run, rendered offscreen: the default run (the README's picture) or any.

    MUJOCO_GL=egl python experiments/talos/render_run.py [--out OUT.png]
    MUJOCO_GL=egl python experiments/talos/render_run.py --scene empty --adapt none \
        --push 4.5:15.6:-2,-1,0 --times 4.4 5.0 5.6 6.2 6.8 --out experiments/talos/fall.png

Renders the MuJoCo scene at the given instants of the closed-loop run (the
last frame when the run ends first: a fall) and writes them side by side.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from fapa.cli import DEFAULT_ADAPT, DEFAULT_PLANT, DEFAULT_PUSHES, DEFAULT_SCENE
from fapa.run import RunConfig, run
from fapa.sim.fullbody_run import FullBodyRunPlant
from fapa.sim.push import parse_push

TIMES = [1.0, 4.52, 7.0, 8.55, 12.0, 15.0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=DEFAULT_SCENE)
    ap.add_argument("--adapt", default=DEFAULT_ADAPT)
    ap.add_argument("--push", action="append", default=None, help="as fapa run --push")
    ap.add_argument("--times", type=float, nargs="+", default=TIMES, help="instants [s]")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "default_run.png")
    args = ap.parse_args()
    specs = DEFAULT_PUSHES if args.push is None else args.push
    times = list(args.times)
    shown: list[float] = []
    frames: list[np.ndarray] = []
    renderer: list[mujoco.Renderer] = []
    original = FullBodyRunPlant.step

    def step(self: FullBodyRunPlant, command: Any, dt: float) -> None:
        original(self, command, dt)
        p = self.plant
        if not renderer:
            p.model.vis.global_.offwidth = 400
            p.model.vis.global_.offheight = 520
            renderer.append(mujoco.Renderer(p.model, 520, 400))
        if p.fall_reason() is not None and times:
            times[:] = [p.time]  # the run ends here: show the fall
        while times and p.time >= times[0] - 1e-9:
            shown.append(times.pop(0))
            com, _ = p.measured_com()
            cam = mujoco.MjvCamera()
            cam.lookat[:] = com - [0, 0, 0.15]
            cam.azimuth, cam.elevation, cam.distance = 115.0, -14.0, 3.6
            renderer[0].update_scene(p.data, cam)
            frames.append(renderer[0].render().copy())

    FullBodyRunPlant.step = step  # type: ignore[method-assign]  # renders after each physics tick
    cfg = RunConfig(
        scene=args.scene,
        plant=DEFAULT_PLANT,
        adapt=args.adapt,
        pushes=tuple(parse_push(p) for p in specs),
    )
    s = run(cfg).summary
    print(s["outcome"], s["t_end"], s["reason"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(frames), figsize=(2.2 * len(frames), 3.1))
    for ax, img, t in zip(np.atleast_1d(axes), frames, shown, strict=False):
        ax.imshow(img)
        ax.set_axis_off()
        label = f"t = {t:.2f} s" + (
            " (push)" if any(abs(t - parse_push(p).t) < 0.1 for p in specs) else ""
        )
        ax.set_title(label, fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=130)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
