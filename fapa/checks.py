"""Input checks shared by the scene, robot and sweep files and the command line.

Numbers are finite ``int`` or ``float`` (not ``bool``) within a documented
range; text files are decoded as UTF-8 and parsed as TOML with a message naming
the file; output paths are checked writable and distinct from the inputs and
from each other before anything runs. Every failure is an
:class:`fapa.errors.InputError` (or the subclass given) naming the field.
"""

from __future__ import annotations

import errno
import math
import os
import sys
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TypeGuard

from fapa.errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

WORLD_EXTENT = 1000.0
"""Largest |coordinate| of a block, waypoint or footstep [m]."""
MAX_SIM_TIME = 3600.0
"""Longest simulated time of a run, push time or plan phase [s]."""


def is_number(v: object) -> TypeGuard[int | float]:
    """Whether v is an int or a float (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def number(
    value: object,
    where: str,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    error: type[InputError] = InputError,
) -> float:
    """``value`` as a float, finite and in [lo, hi] (``(lo, hi]`` when ``lo_open``).

    Raises:
        error: not a number, not finite, or outside the range (names ``where``).
    """
    if not is_number(value) or not math.isfinite(float(value)):
        raise error(f"{where}: expected a finite number, got {value!r}")
    x = float(value)
    below = lo is not None and (x <= lo if lo_open else x < lo)
    if below or (hi is not None and x > hi):
        raise error(f"{where}: must be in {_range(lo, hi, lo_open)}, got {x:g}")
    return x


def integer(
    value: object,
    where: str,
    lo: int | None = None,
    hi: int | None = None,
    *,
    error: type[InputError] = InputError,
) -> int:
    """``value`` as an int in [lo, hi] (a float is refused).

    Raises:
        error: not an integer or outside the range (names ``where``).
    """
    if not isinstance(value, int) or isinstance(value, bool):
        raise error(f"{where}: expected an integer, got {value!r}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise error(f"{where}: must be in {_range(lo, hi, False)}, got {value}")
    return value


def _range(lo: float | None, hi: float | None, lo_open: bool) -> str:
    left = "(-inf" if lo is None else f"{'(' if lo_open else '['}{lo:g}"
    right = "inf)" if hi is None else f"{hi:g}]"
    return f"{left}, {right}"


def table(value: object, where: str, error: type[InputError] = InputError) -> dict[str, Any]:
    """``value`` as a TOML table.

    Raises:
        error: not a table.
    """
    if not isinstance(value, dict):
        raise error(f"{where}: expected a table, got {value!r}")
    return value


def field(
    data: Mapping[str, Any],
    key: str,
    where: str,
    ranges: Mapping[str, tuple[float, float, bool]],
    error: type[InputError] = InputError,
    default: float | None = None,
) -> float:
    """The number ``data[key]`` within ``ranges[key]`` = (lo, hi, lo open), or ``default``.

    Raises:
        error: missing and without a default, or not a number in its range.
    """
    if key not in data:
        if default is None:
            raise error(f"{where}: missing field {key!r}")
        return default
    lo, hi, lo_open = ranges[key]
    return number(data[key], f"{where}.{key}", lo, hi, lo_open=lo_open, error=error)


def tables(
    values: list[Any],
    where: str,
    fields: set[str] | frozenset[str],
    error: type[InputError] = InputError,
) -> Iterator[tuple[str, dict[str, Any]]]:
    """(``where[i]``, table) of each entry of an array of tables, each checked a table
    with only known ``fields``.

    Raises:
        error: an entry is not a table or has an unknown field.
    """
    for i, value in enumerate(values):
        w = f"{where}[{i}]"
        known_fields(table(value, w, error), fields, w, error)
        yield w, value


def known_fields(
    data: Mapping[str, Any],
    fields: set[str] | frozenset[str],
    where: str,
    error: type[InputError] = InputError,
) -> None:
    """Refuse fields of ``data`` outside ``fields`` (the message lists the valid ones)."""
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise error(
            f"{where}: unknown field(s) {', '.join(map(repr, unknown))}; "
            f"valid fields: {', '.join(sorted(fields))}"
        )


def read_text(path: Path, what: str, error: type[InputError] = InputError) -> str:
    """The UTF-8 text of a file.

    Raises:
        error: missing, a folder, unreadable or not UTF-8 (names the file).
    """
    try:
        if path.is_dir():
            raise error(f"{what} {show(path)} is a folder, not a file")
        if not path.is_file():
            raise error(f"{what} {show(path)} does not exist")
        data = path.read_bytes()
    except OSError as exc:  # a name too long, no permission, ...
        raise error(f"{what} {show(path)}: cannot read: {exc.strerror or exc}") from exc
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            f"{what} {show(path)}: not UTF-8 text (byte {exc.start}: {data[exc.start]:#04x})"
        ) from exc


def read_toml(
    path: Path, what: str, error: type[InputError] = InputError
) -> tuple[dict[str, Any], str]:
    """A TOML file: (data, text).

    Raises:
        error: unreadable, not UTF-8 or not valid TOML (names the file).
    """
    text = read_text(path, what, error)
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path.name}: not valid TOML: {exc}") from exc
    except RecursionError as exc:
        raise error(f"{path.name}: not valid TOML: nested too deeply") from exc


def check_output(path: Path, what: str) -> None:
    """Refuse an output file that cannot be written, before anything is written.

    The file may exist (it is replaced when the new one is complete) but not as
    a folder; its nearest existing folder must accept a new file (probed with
    a temporary file, removed at once).

    Raises:
        InputError: the path names a folder, lies under a file, is too long or
            its folder is not writable.
    """
    if not str(path) or not path.name:
        raise InputError(f"{what}: empty path")
    if len(os.fsencode(path.name)) > 200:
        # the temporary name adds ~30 characters to the file name; NAME_MAX is 255
        raise InputError(f"{what} {show(path)}: file name longer than 200 bytes")
    try:
        _check_folder(path, what)
    except OSError as exc:
        raise InputError(f"{what} {show(path)}: {exc.strerror or exc}") from exc


def _check_folder(path: Path, what: str) -> None:
    if path.is_dir():
        raise InputError(f"{what} {show(path)} is a folder")
    folder = path.parent
    while not folder.exists():
        if folder == folder.parent:
            break
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(f"{what} {show(path)}: {show(folder)} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".fapa-probe-", dir=folder)
    except OSError as exc:
        reason = "no space left" if exc.errno == errno.ENOSPC else exc.strerror
        raise InputError(f"{what} {show(path)}: cannot write in {show(folder)}: {reason}") from exc
    os.close(fd)
    os.unlink(probe)


def check_paths(outputs: Mapping[str, Path | None], inputs: Mapping[str, Path | None]) -> None:
    """Check every output (:func:`check_output`), distinct from each other and from the inputs.

    Args:
        outputs: option name → output path (None: not written).
        inputs: what → input file (None: none).

    Raises:
        InputError: naming the two options that name the same file.
    """
    seen: dict[Path, str] = {}
    for what, p in inputs.items():
        if p is not None:
            seen[_identity(p)] = what
    for what, p in outputs.items():
        if p is None:
            continue
        check_output(p, what)
        key = _identity(p)
        if key in seen:
            raise InputError(f"{what} {show(p)} is the same file as {seen[key]}")
        seen[key] = what


def show(path: Path | str) -> str:
    """A path for a message: quoted, its middle cut when longer than 80 characters."""
    text = str(path)
    return repr(text if len(text) <= 80 else f"{text[:38]}...{text[-38:]}")


def _identity(path: Path) -> Path:
    return Path(os.path.realpath(path))
