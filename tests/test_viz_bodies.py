"""Tests of fapa.viz.bodies: body poses reach the recording whatever the flush boundaries."""

from __future__ import annotations

from pathlib import Path

from recordings import record_small_run, rows_of


def test_body_poses_arrive_for_every_recorded_frame(tmp_path: Path) -> None:
    path = record_small_run(tmp_path / "poses.rrd", full_body=False, flush_every=7)
    assert path is not None
    # nothing lost, whatever the flush boundaries
    assert rows_of(path, "/robot/body/torso_2", "Transform3D:translation") == 50
