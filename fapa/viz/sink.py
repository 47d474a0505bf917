"""The recording sink: a rerun stream saved to a file that appears only when it closes well.

Every part of a recording logs through one :class:`RecordingSink`: on one
timeline ``sim_time`` [s], to entity paths made of safe names.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from fapa.atomic import AtomicPath
from fapa.viz.style import Rgba

log = logging.getLogger(__name__)

TIMELINE = "sim_time"
"""Name of the simulation-time timeline [s]."""

_SAFE = re.compile(r"[^A-Za-z0-9_\-]")


def entity_part(name: str) -> str:
    """A name as one entity path part (characters outside [A-Za-z0-9_-] become '_')."""
    return _SAFE.sub("_", name) or "_"


def yaw_quaternions(yaw: np.ndarray) -> np.ndarray:
    """(N, 4) xyzw quaternions of rotations by yaw [rad] about z."""
    half = 0.5 * np.asarray(yaw, dtype=float).reshape(-1)
    q = np.zeros((half.size, 4))
    q[:, 2] = np.sin(half)
    q[:, 3] = np.cos(half)
    return q


def time_column(times: Any) -> list[rr.TimeColumn]:
    """The index of a column send: ``times`` [s] on the timeline."""
    return [rr.TimeColumn(TIMELINE, duration=times)]


class RecordingSink:
    """A rerun stream written to a temporary file beside ``path``, renamed on :meth:`close`.

    Args:
        path: the recording to write (its folder is created).
        application_id: rerun application id.

    Attributes:
        path: the recording.
        part: the temporary file being written.
    """

    def __init__(self, path: Path, application_id: str) -> None:
        self.path = Path(path)
        self._output = AtomicPath(self.path)
        self.part = self._output.tmp
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(application_id)
        self.rec.set_log_tick_enabled(False)
        self.rec.set_log_time_enabled(False)
        self.rec.save(self.part)

    def at(self, t: float) -> None:
        """Log what follows at time t [s]."""
        self.rec.set_time(TIMELINE, duration=float(t))

    def log(self, entity: str, *archetypes: rr.AsComponents) -> None:
        """Log at the current time."""
        self.rec.log(entity, *archetypes)

    def static(self, entity: str, *archetypes: rr.AsComponents) -> None:
        """Log for all times (styles, the terrain)."""
        self.rec.log(entity, *archetypes, static=True)

    def series(self, entity: str, name: str, color: Rgba, width: float = 1.5) -> None:
        """The style of a time series."""
        self.static(entity, rr.SeriesLines(names=name, colors=color, widths=width))

    def send(self, entity: str, times: Any, columns: Sequence[Any] | Any) -> None:
        """Send columns indexed by ``times`` [s]."""
        self.rec.send_columns(entity, indexes=time_column(times), columns=columns)

    def close(self, ok: bool) -> Path | None:
        """Flush and end the stream; keep the file at ``path`` when ok, else delete it.

        Returns:
            ``path`` when kept, else None.
        """
        try:
            self.rec.flush()
        except BaseException:
            ok = False
            raise
        finally:
            self.rec.disconnect()
            if ok:
                self._output.commit()
                log.info("recording written to %s", self.path)
            else:
                self._output.discard()
        return self.path if ok else None
