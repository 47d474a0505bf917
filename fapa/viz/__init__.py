"""Rerun recordings of a run (the only part of fapa that imports rerun).

``import fapa.viz`` does not import rerun: :class:`RunRecorder` is loaded on
first access, and :class:`BodyMesh` is plain data, so a plant can describe its
meshes without pulling rerun into a run that records nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from fapa.errors import InputError

if TYPE_CHECKING:
    from fapa.viz.recorder import RunRecorder

__all__ = ["BodyMesh", "RunRecorder"]


@dataclass(frozen=True, eq=False)
class BodyMesh:
    """The visual mesh of one rigid body, in the body frame.

    Attributes:
        name: body name (becomes the entity ``robot/body/<name>``).
        vertices: (V, 3) vertex positions in the body frame [m], stored as float32.
        faces: (F, 3) vertex indices of the triangles, stored as int32.
        color: RGBA in [0, 1] (MuJoCo's ``geom_rgba`` convention).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    color: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)

    def __post_init__(self) -> None:
        v = np.ascontiguousarray(self.vertices, dtype=np.float32)
        f = np.ascontiguousarray(self.faces, dtype=np.int32)
        if v.ndim != 2 or v.shape[1] != 3:
            raise InputError(f"mesh {self.name!r}: vertices must be (V, 3), got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3:
            raise InputError(f"mesh {self.name!r}: faces must be (F, 3), got {f.shape}")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise InputError(
                f"mesh {self.name!r}: face indices must lie in 0..{len(v) - 1}, "
                f"got {f.min()}..{f.max()}"
            )
        if len(self.color) != 4 or not all(0.0 <= c <= 1.0 for c in self.color):
            raise InputError(f"mesh {self.name!r}: color must be RGBA in [0, 1], got {self.color}")
        v.setflags(write=False)
        f.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        object.__setattr__(self, "color", tuple(float(c) for c in self.color))


def __getattr__(name: str) -> Any:
    if name == "RunRecorder":
        from fapa.viz.recorder import RunRecorder

        return RunRecorder
    raise AttributeError(f"module 'fapa.viz' has no attribute {name!r}")
