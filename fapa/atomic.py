"""Atomic output files: written under a temporary name beside the target, renamed when complete.

A reader of ``path`` sees the previous file or the complete new one, never a
partial one. The temporary, ``.<name>.<pid>.<random>.part`` in the target's
folder (same file system, so the rename is atomic), is unique to the process
and the call, so two writers of the same path never share one; it is removed
when the write fails.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from types import TracebackType

__all__ = ["AtomicPath", "temporaries", "write_bytes", "write_text"]

SUFFIX = ".part"
"""Suffix of every temporary file."""


class AtomicPath:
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

    def commit(self) -> Path:
        """Rename the temporary to ``path`` (replacing it); on failure remove the temporary."""
        try:
            os.replace(self.tmp, self.path)
        except BaseException:
            self.discard()
            raise
        return self.path

    def discard(self) -> None:
        """Remove the temporary if it exists; ``path`` is left as it was."""
        self.tmp.unlink(missing_ok=True)

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()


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


def temporaries(folder: str | os.PathLike[str], name: str = "*") -> list[Path]:
    """Temporaries in ``folder`` of targets matching the glob ``name`` (e.g. left by a kill)."""
    return sorted(Path(folder).glob(f".{name}.*{SUFFIX}"))
