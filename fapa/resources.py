"""Where the shipped scenes and robots live, installed or in a checkout."""

from __future__ import annotations

from pathlib import Path

import fapa.robots
import fapa.scenes


def scenes_dir() -> Path:
    """Folder holding the shipped ``*.toml`` scene files."""
    return Path(fapa.scenes.__file__).resolve().parent


def robots_dir() -> Path:
    """Folder holding one sub-folder per shipped robot."""
    return Path(fapa.robots.__file__).resolve().parent
