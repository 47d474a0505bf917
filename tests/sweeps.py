"""Fake case runners and specs shared by the sweep tests.

The runners are module-level functions: the worker processes import them by
reference.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from fapa.sweep import VOLATILE_COLUMNS


def fake_threshold(config):
    """Survives every push below 7.3 m/s²."""
    m = config.pushes[0].magnitude
    return {"outcome": "completed" if m < 7.3 else "infeasible", "reason": "", "t_end": 1.0}


def fake_faults(config):
    """1: raises, 2: hangs, 3: kills its process, anything else: completes."""
    m = config.pushes[0].magnitude
    if m == 1.0:
        raise RuntimeError("boom")
    if m == 2.0:
        time.sleep(600.0)
    if m == 3.0:
        os._exit(7)
    return {"outcome": "completed", "reason": "", "t_end": 1.0}


SMALL = """
description = "small template sweep"
scenes = ["empty"]
directions = [[-2, -1, 0], [1, 0, 0], [0, 1, 0]]
times = [4.5]
bisection = { lo = 0.0, hi = 16.0, tol = 4.0 }
settle = 1.0
time_limit = 120.0
"""
SMALL_RUNS = 12  # 3 cases × (lo, hi, 2 halvings)


def spec_file(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def stable_rows(rows):
    return sorted(
        ({k: v for k, v in r.items() if k not in VOLATILE_COLUMNS} for r in rows),
        key=lambda r: r["run_id"],
    )
