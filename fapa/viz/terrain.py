"""The terrain of a recording (static): blocks as translucent boxes, patches at their height.

``world/blocks`` holds the blocks; ``world/patches/<i>/{surface,outline,label}``
each reduced convex patch, filled, outlined and labelled with its index,
coloured by height level.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from fapa.viz.sink import RecordingSink, yaw_quaternions
from fapa.viz.style import BLOCK, PATCH_LIFT, PATCH_PALETTE
from fapa.world import World


def log_world(sink: RecordingSink, world: World) -> None:
    """Terrain blocks (translucent boxes) and patches (filled, outlined, labelled), static."""
    if world.blocks:
        bottom = min(0.0, min(float(b.z) for b in world.blocks)) - 0.05
        centers = [(b.x, b.y, 0.5 * (b.z + bottom)) for b in world.blocks]
        half = [(0.5 * b.lx, 0.5 * b.ly, max(0.5 * (b.z - bottom), 1e-3)) for b in world.blocks]
        sink.static(
            "world/blocks",
            rr.Boxes3D(
                centers=centers,
                half_sizes=half,
                quaternions=yaw_quaternions(np.array([b.yaw for b in world.blocks])),
                colors=BLOCK,
                fill_mode="transparentfillmajorwireframe",
                radii=0.002,
                labels=[f"block {i} (z={b.z:.3f} m)" for i, b in enumerate(world.blocks)],
                show_labels=False,
            ),
        )
    levels = sorted({round(float(p.z), 6) for p in world.patches})
    for patch in world.patches:
        color = PATCH_PALETTE[levels.index(round(float(patch.z), 6)) % len(PATCH_PALETTE)]
        z = float(patch.z) + PATCH_LIFT
        v = np.column_stack([patch.vertices, np.full(len(patch.vertices), z)])
        fan = np.array([(0, k, k + 1) for k in range(1, len(v) - 1)], dtype=np.uint32)
        base = f"world/patches/{patch.index}"
        sink.static(
            f"{base}/surface",
            rr.Mesh3D(
                vertex_positions=v,
                triangle_indices=fan,
                vertex_normals=np.tile([0.0, 0.0, 1.0], (len(v), 1)),
                albedo_factor=color,
            ),
        )
        sink.static(
            f"{base}/outline",
            rr.LineStrips3D([np.vstack([v, v[:1]])], radii=0.004, colors=(*color[:3], 255)),
        )
        c = patch.centroid
        sink.static(
            f"{base}/label",
            rr.Points3D(
                [(c[0], c[1], z)],
                radii=0.004,
                colors=(255, 255, 255, 255),
                labels=[f"{patch.index}"],
                show_labels=True,
            ),
        )
