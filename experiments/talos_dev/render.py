"""Offscreen rendering helpers for looking at the robot (MUJOCO_GL=egl)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np


def make_renderer(model: mujoco.MjModel, width: int = 640, height: int = 480) -> mujoco.Renderer:
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    return mujoco.Renderer(model, height, width)


def frame(
    renderer: mujoco.Renderer,
    data: mujoco.MjData,
    lookat=None,
    azimuth=135.0,
    elevation=-15.0,
    distance=2.8,
    show_collision: bool = False,
) -> np.ndarray:
    cam = mujoco.MjvCamera()
    cam.lookat[:] = data.subtree_com[1] if lookat is None else lookat
    cam.azimuth, cam.elevation, cam.distance = azimuth, elevation, distance
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 0
    opt.geomgroup[0] = 1
    opt.geomgroup[2] = 1
    if show_collision:
        opt.geomgroup[3] = 1
    renderer.update_scene(data, cam, opt)
    return renderer.render()


def save_png(path: str, images: list[np.ndarray]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img = np.concatenate(images, axis=1)
    plt.imsave(path, img)
