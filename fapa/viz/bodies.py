"""The robot's bodies in a recording: one static mesh per body, then their poses over time.

``robot/body/<name>`` holds a body's mesh (vertices in the body frame) and its
pose as a transform per recorded frame, buffered and sent as one column per
body.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import rerun as rr

from fapa.errors import InputError
from fapa.viz import BodyMesh
from fapa.viz.sink import RecordingSink, entity_part

log = logging.getLogger(__name__)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (V, 3) of a triangle mesh."""
    v = vertices.astype(np.float64)
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return n.astype(np.float32)


class BodyLog:
    """Body meshes and buffered body poses.

    Args:
        sink: where to log.
        capacity: frames buffered before they are sent.
    """

    def __init__(self, sink: RecordingSink, capacity: int) -> None:
        self._sink = sink
        self._cap = capacity
        self.mesh_names: tuple[str, ...] = ()
        """The bodies of :meth:`log_meshes`, in order."""
        self._paths: dict[str, str] = {}
        self._names: tuple[str, ...] = ()
        self._t = np.empty(capacity)
        self._p = np.empty((0, capacity, 3))
        self._q = np.empty((0, capacity, 4))
        self._n = 0
        self._mismatch_warned = False

    def log_meshes(self, meshes: Sequence[BodyMesh]) -> None:
        """One static mesh per body at ``robot/body/<name>``, vertices in the body frame."""
        names = [m.name for m in meshes]
        if len(set(names)) != len(names):
            raise InputError(f"body mesh names must be unique, got {names}")
        for m in meshes:
            rgba = tuple(round(255 * c) for c in m.color)
            self._sink.static(
                self._path(m.name),
                rr.Mesh3D(
                    vertex_positions=m.vertices,
                    triangle_indices=m.faces.astype(np.uint32),
                    vertex_normals=vertex_normals(m.vertices, m.faces),
                    albedo_factor=rgba,
                ),
            )
        self.mesh_names = tuple(names)

    def _path(self, name: str) -> str:
        path = self._paths.get(name)
        if path is None:
            path = f"robot/body/{entity_part(name)}"
            if path in self._paths.values():
                raise InputError(f"body name {name!r} collides with another once made a path")
            self._paths[name] = path
        return path

    def log_tick_poses(self, t: float, positions: np.ndarray, quaternions: np.ndarray) -> None:
        """Poses of the bodies of :meth:`log_meshes`, in their order, at time t [s].

        Poses of another number of bodies are not recorded (with one warning).
        """
        if len(self.mesh_names) == len(positions):
            self.add(t, self.mesh_names, positions, quaternions)
        elif not self._mismatch_warned:
            self._mismatch_warned = True
            log.warning(
                "ticks carry %d body poses but %d body meshes were logged; "
                "body poses from ticks are not recorded",
                len(positions),
                len(self.mesh_names),
            )

    def add(
        self, t: float, names: Sequence[str], positions: np.ndarray, quaternions: np.ndarray
    ) -> None:
        """Buffer the poses of bodies ``names`` at time t [s]: positions (B, 3), xyzw (B, 4)."""
        if names is not self._names and tuple(names) != self._names:
            self.flush()
            self._names = tuple(names)
            for name in self._names:
                self._path(name)
            b = len(self._names)
            self._p = np.empty((b, self._cap, 3))
            self._q = np.empty((b, self._cap, 4))
        b = len(self._names)
        if np.shape(positions) != (b, 3) or np.shape(quaternions) != (b, 4):
            raise InputError(
                f"body poses for {b} bodies need positions (B, 3) and quaternions (B, 4), "
                f"got {np.shape(positions)} and {np.shape(quaternions)}"
            )
        k = self._n
        self._t[k] = t
        self._p[:, k] = positions
        self._q[:, k] = quaternions
        self._n = k + 1
        if self._n == self._cap:
            self.flush()

    def flush(self) -> None:
        """Send the buffered poses, one transform column per body."""
        n = self._n
        if n == 0:
            return
        for i, name in enumerate(self._names):
            self._sink.send(
                self._paths[name],
                self._t[:n],
                rr.Transform3D.columns(translation=self._p[i, :n], quaternion=self._q[i, :n]),
            )
        self._n = 0
