"""Atomic output files: written under a temporary name beside the target, renamed when complete.

A reader of ``path`` sees the previous file or the complete new one, never a
partial one. The temporary, ``.<name>.<pid>.<random>.part`` in the target's
folder (same file system, so the rename is atomic), is unique to the process
and the call, so two writers of the same path never share one; it is removed
when the write fails. Every temporary of the process that is neither
committed nor discarded is listed, so that an interrupted command (SIGINT,
SIGTERM) removes them: :func:`discard_pending`; those of a killed process
(SIGKILL) are removed by the next commit of the same target.
"""

from __future__ import annotations

import glob
import os
import secrets
from pathlib import Path
from types import TracebackType

__all__ = [
    "AtomicPath",
    "KeptIfComplete",
    "discard_pending",
    "remove_stale",
    "temporaries",
    "write_bytes",
    "write_text",
]

SUFFIX = ".part"
"""Suffix of every temporary file."""

_PENDING: dict[Path, int] = {}
"""Temporaries of this process not yet committed or discarded (path → pid that made it)."""


class KeptIfComplete:
    """An output that, as a context manager, is kept when its block ends and discarded
    when the block raises: leaving calls ``close(ok=<no exception>)``."""

    def close(self, ok: bool = True) -> Path | None:
        """Keep the output (``ok``) or discard it; returns the path kept, else None."""
        raise NotImplementedError

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close(ok=exc_type is None)


class AtomicPath(KeptIfComplete):
    """A temporary path beside ``path`` that becomes ``path`` on :meth:`commit`.

    For writers that open a path themselves (pyarrow, matplotlib, rerun). As a
    context manager it gives the temporary path, commits when the block ends
    and discards the temporary when the block raises::

        with AtomicPath(out) as tmp:
            table.write(tmp)

    Attributes:
        path: the file to write.
        tmp: the temporary file (not created here).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        token = secrets.token_hex(4)
        self.tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.{token}{SUFFIX}")
        _PENDING[self.tmp] = os.getpid()

    def commit(self) -> Path:
        """Rename the temporary to ``path`` (replacing it); on failure remove the temporary."""
        try:
            os.replace(self.tmp, self.path)
        except BaseException:
            self.discard()
            raise
        _PENDING.pop(self.tmp, None)
        remove_stale(self.path)
        return self.path

    def discard(self) -> None:
        """Remove the temporary if it exists; ``path`` is left as it was."""
        self.tmp.unlink(missing_ok=True)
        _PENDING.pop(self.tmp, None)

    def close(self, ok: bool = True) -> Path | None:
        """:meth:`commit` (``ok``) or :meth:`discard`; returns ``path`` when committed."""
        if ok:
            return self.commit()
        self.discard()
        return None

    def __enter__(self) -> Path:
        return self.tmp


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    with AtomicPath(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``path``."""
    with AtomicPath(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def discard_pending() -> list[Path]:
    """Remove every temporary this process made and did not commit or discard (interrupts).

    Returns:
        the temporaries removed.
    """
    pid = os.getpid()
    removed = []
    for tmp, owner in list(_PENDING.items()):
        if owner != pid:  # a forked child does not remove its parent's files
            continue
        _PENDING.pop(tmp, None)
        try:
            tmp.unlink()
        except OSError:
            continue
        removed.append(tmp)
    return removed


def remove_stale(path: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporaries of ``path`` left by processes that are gone (a SIGKILL).

    Returns:
        the temporaries removed.
    """
    target = Path(path)
    removed = []
    for tmp in temporaries(target.parent, glob.escape(target.name)):
        try:
            pid = int(tmp.name[len(target.name) + 2 :].split(".")[0])
            os.kill(pid, 0)  # raises when no such process
        except ProcessLookupError:
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
        except (ValueError, PermissionError):
            continue  # not ours to judge: another user's process, or not a temporary of ours
    return removed


def temporaries(folder: str | os.PathLike[str], name: str = "*") -> list[Path]:
    """Temporaries in ``folder`` of targets matching the glob ``name`` (e.g. left by a kill)."""
    return sorted(Path(folder).glob(f".{name}.*{SUFFIX}"))
