"""Tests of fapa.viz.recorder: the run recorder writes complete, readable .rrd files or none."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from recordings import (
    FOOT_LENGTH,
    FOOT_WIDTH,
    record_small_run,
    rerun_cli,
    rows_of,
    small_plan,
    small_world,
    tick_at,
)

from fapa import atomic
from fapa.errors import InputError
from fapa.viz.recorder import RunRecorder


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    out = record_small_run(path)
    assert out == path
    return path


def test_a_closed_recording_is_complete_and_its_partial_file_is_gone(recording: Path) -> None:
    assert recording.is_file() and recording.stat().st_size > 0
    assert not atomic.temporaries(recording.parent, recording.name)
    verified = rerun_cli("rrd", "verify", str(recording))
    assert verified.returncode == 0, verified.stderr + verified.stdout


def test_the_recording_holds_the_expected_entities(recording: Path) -> None:
    printed = rerun_cli("rrd", "print", str(recording))
    assert printed.returncode == 0, printed.stderr
    text = printed.stdout + printed.stderr
    for entity in (
        "/world/blocks",
        "/world/patches/0/surface",
        "/world/patches/0/outline",
        "/world/patches/1/label",
        "/plan/candidate",
        "/plan/executed",
        "/plan/adapted",
        "/plan/moving_box",
        "/robot/com",
        "/robot/com_trail",
        "/robot/com_reference",
        "/robot/zmp",
        "/robot/capture_point",
        "/robot/zmp_prediction",
        "/robot/soles/left",
        "/robot/soles/right",
        "/robot/contact_forces/right",
        "/robot/push",
        "/robot/body/base_link",
        "/robot/body/torso_2",
        "/mpc/solve_ms",
        "/mpc/margin/x",
        "/mpc/margin/z",
        "/fapa/solve_ms",
        "/fapa/failures",
        "/tracking/com",
        "/estimation/capture_point",
        "/estimation/com_velocity",
        "/forces/left",
        "/timing/nominal",
        "/timing/adapted",
        "/timing/bands/adapted",
        "/events",
    ):
        assert f"- {entity} -" in text, f"{entity} missing from the recording"
    assert "Transform3D:translation" in text and "Mesh3D:vertex_positions" in text
    assert "StateChange:state" in text
    assert "Blueprint" in text  # the layout travels with the data


def test_a_failed_run_leaves_no_file(tmp_path: Path) -> None:
    path = tmp_path / "failed.rrd"
    rec = RunRecorder(path, foot_length=FOOT_LENGTH, foot_width=FOOT_WIDTH)
    rec.log_world(small_world())
    assert rec.part.exists() and rec.part.parent == path.parent
    assert rec.close(ok=False) is None
    assert not path.exists() and not rec.part.exists()
    assert rec.close(ok=True) is None  # closing again changes nothing


def test_an_exception_inside_the_context_manager_leaves_no_file(tmp_path: Path) -> None:
    path = tmp_path / "raised.rrd"
    with pytest.raises(RuntimeError, match="boom"):
        with RunRecorder(path, foot_length=FOOT_LENGTH, foot_width=FOOT_WIDTH) as rec:
            rec.log_tick(tick_at(0.01, small_plan(small_world()), True))
            raise RuntimeError("boom")
    assert not path.exists()
    assert not atomic.temporaries(tmp_path)


def test_decimation_keeps_every_nth_tick(tmp_path: Path) -> None:
    path = tmp_path / "decimated.rrd"
    plan = small_plan(small_world())
    with RunRecorder(path, foot_length=FOOT_LENGTH, foot_width=FOOT_WIDTH, decimate=5) as rec:
        for k in range(1, 51):
            rec.log_tick(tick_at(0.01 * k, plan, False))
    assert rows_of(path, "/robot/com", "Points3D:positions") == 10


def test_every_fapa_solve_reaches_the_file_from_the_buffer(recording: Path) -> None:
    # record_small_run logs 6 FAPA solves; they are buffered and sent at close
    for entity in ("/fapa/solve_ms", "/fapa/failures", "/fapa/adaptations"):
        assert rows_of(recording, entity, "Scalars:scalars") == 6, entity


def test_bad_arguments_are_refused_with_the_bad_value(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="decimate"):
        RunRecorder(tmp_path / "x.rrd", foot_length=0.2, foot_width=0.1, decimate=0)
    with pytest.raises(InputError, match="foot_length"):
        RunRecorder(tmp_path / "x.rrd", foot_length=0.0, foot_width=0.1)
    with RunRecorder(tmp_path / "y.rrd", foot_length=0.2, foot_width=0.1) as rec:
        plan = small_plan(small_world())
        with pytest.raises(InputError, match="executed"):
            rec.log_plan(0.0, plan, executed=len(plan.steps) + 1)
        with pytest.raises(InputError, match="quaternions"):
            rec.log_body_poses(0.0, ["a", "b"], np.zeros((2, 3)), np.zeros((3, 4)))
