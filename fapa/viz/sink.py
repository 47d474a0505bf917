"""The recording sink: a rerun stream saved to a file that appears only when it closes well.

Every part of a recording logs through one :class:`RecordingSink`: on one
timeline ``sim_time`` [s], to entity paths made of safe names. The stream can
also (or instead) go live to a rerun viewer over gRPC.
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


FLUSH_TIMEOUT = 30.0
"""Time allowed to send what is left to a live viewer when the stream closes [s]."""


class RecordingSink:
    """A rerun stream written to a temporary file beside ``path``, renamed on :meth:`close`.

    Args:
        path: the recording to write (its folder is created); None: no file.
        application_id: rerun application id.
        connect: also stream to the rerun viewer or server at this gRPC URL.

    Attributes:
        path: the recording, or None.
        part: the temporary file being written, or None.
    """

    def __init__(self, path: Path | None, application_id: str, connect: str | None = None) -> None:
        self.path = None if path is None else Path(path)
        self._output = None if self.path is None else AtomicPath(self.path)
        self.part = None if self._output is None else self._output.tmp
        self._live = connect is not None
        sinks: list[Any] = []
        if self.path is not None and self.part is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(self.part))
        if connect is not None:
            sinks.append(rr.GrpcSink(connect))
        if not sinks:
            raise ValueError("a recording needs a file or a viewer to go to")
        self.rec = rr.RecordingStream(application_id)
        self.rec.set_log_tick_enabled(False)
        self.rec.set_log_time_enabled(False)
        self.rec.set_sinks(*sinks)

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
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT if self._live else 1e38)
        except BaseException:
            ok = False
            raise
        finally:
            self.rec.disconnect()
            if self._output is not None:
                if ok:
                    self._output.commit()
                    log.info("recording written to %s", self.path)
                else:
                    self._output.discard()
        return self.path if ok else None
