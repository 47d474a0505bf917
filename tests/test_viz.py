"""Tests of fapa.viz: the run recorder writes complete, readable .rrd files or none."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fapa.errors import InputError
from fapa.plan import Plan, walk_plan
from fapa.telemetry import SoleFrame, TickRecord
from fapa.viz import BodyMesh
from fapa.viz.recorder import RunRecorder, phase_changes
from fapa.world import Block, World, build_world

FOOT_LENGTH, FOOT_WIDTH = 0.2, 0.1
FOOT_RADIUS = 0.5 * math.hypot(FOOT_LENGTH, FOOT_WIDTH)


def rerun_cli(*args: str) -> subprocess.CompletedProcess[str]:
    """The rerun CLI shipped with the installed wheel."""
    return subprocess.run(
        [sys.executable, "-m", "rerun", *args], capture_output=True, text=True, timeout=120
    )


def rows_of(path: Path, entity: str, column: str) -> int:
    """Rows of an entity's chunks holding a column, as `rerun rrd print` lists them."""
    printed = rerun_cli("rrd", "print", "--entity", entity, str(path))
    return sum(
        int(line.split(" with ")[1].split(" rows")[0])
        for line in printed.stdout.splitlines()
        if column in line
    )


def small_world() -> World:
    return build_world(
        [Block(0.6, 0.0, 2.0, 1.2, 0.0), Block(2.1, 0.0, 1.0, 1.2, 0.05)], FOOT_RADIUS
    )


def small_plan(world: World) -> Plan:
    return walk_plan([[0.0, 0.0], [2.2, 0.0]], 0.25, 0.2, 0.1, 0.4, heights=world)


def cube(name: str, half: float, color: tuple[float, float, float, float]) -> BodyMesh:
    v = half * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    faces = [
        (0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
        (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3),
    ]  # fmt: skip
    return BodyMesh(name, v, np.array(faces), color)


def tick_at(t: float, plan: Plan, full_body: bool) -> TickRecord:
    """A plausible tick: the CoM drifts forward over the box centre, feet at the first footsteps."""
    box = plan.box_centres(np.array([t]))[0]
    com = box + np.array([0.02 * math.sin(t), 0.0, 0.8])
    left, right = plan.steps[0], plan.steps[1]
    swing = t > 0.3
    lift = np.array([0, 0, 0.05 if swing else 0.0])
    soles = (
        SoleFrame("left", left.position + lift, left.theta, not swing),
        SoleFrame("right", right.position, right.theta, True),
    )
    extra: dict[str, object] = {}
    if full_body:
        extra = {
            "sole_measured": soles,
            "contact_forces": {"right": np.array([1.0, 2.0, 500.0])}
            if swing
            else {"left": np.array([0, 0, 250.0]), "right": np.array([0, 0, 250.0])},
            "tracking_error": {"com": 0.001 * t, "swing": 0.002},
            "body_positions": np.array([com, com + np.array([0, 0, 0.3])]),
            "body_quaternions": np.array([[0, 0, 0, 1.0], [0, 0, math.sin(t), math.cos(t)]]),
        }
    return TickRecord(
        t=t,
        com=com,
        com_velocity=np.array([0.1, 0.0, 0.0]),
        zmp=box.copy(),
        capture_point=com + np.array([0.03, 0, 0]),
        box_centre=box,
        box_size=np.array([0.1, 0.05, 0.02]),
        box_yaw=0.1 * t,
        zmp_prediction=np.column_stack([np.linspace(0, 0.3, 200), np.zeros(200), np.zeros(200)]),
        soles=soles,
        mpc_solve_ms=0.4 + 0.1 * math.cos(t),
        margins=np.array([0.05, 0.02, 0.01]),
        com_reference=com + 0.001,
        **extra,  # type: ignore[arg-type]
    )


def record_small_run(path: Path, full_body: bool = True, **kwargs: object) -> Path | None:
    world = small_world()
    plan = small_plan(world)
    meshes = [cube("base_link", 0.1, (0.8, 0.8, 0.8, 1.0)), cube("torso/2", 0.15, (1, 0, 0, 1))]
    names = [m.name for m in meshes]
    with RunRecorder(path, foot_length=FOOT_LENGTH, foot_width=FOOT_WIDTH, **kwargs) as rec:  # type: ignore[arg-type]
        rec.log_world(world)
        rec.log_candidate_plan(plan)
        rec.log_robot_meshes(meshes)
        current = plan
        for k in range(1, 51):
            t = 0.02 * k
            tick = tick_at(t, current, full_body)
            if full_body:
                rec.log_tick(tick)
            else:
                rec.log_tick(tick)
                rec.log_body_poses(
                    t, names, np.array([tick.com, tick.com]), np.tile([0, 0, 0, 1.0], (2, 1))
                )
            if k == 20:
                rec.log_push(t, np.array([0.0, 1.0, 0.0]), 15.6, tick.com, 0.01, force=1400.0)
            if k % 5 == 0:
                adapted = None
                if k >= 25:
                    moved = [
                        replace(f, y=f.y + 0.05, t_ss=f.t_ss * 0.9) for f in current.steps[2:5]
                    ]
                    current = current.override(2, moved)
                    adapted = range(2, 5)
                    rec.log_fapa(t, 3.2, success=k != 30, adapted=k != 30)
                rec.log_plan(t, current, executed=2 + k // 25, adapted=adapted)
    return rec.close()


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    out = record_small_run(path)
    assert out == path
    return path


def test_a_closed_recording_is_complete_and_its_partial_file_is_gone(recording: Path) -> None:
    assert recording.is_file() and recording.stat().st_size > 0
    assert not recording.with_name(recording.name + ".part").exists()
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


def test_body_poses_arrive_for_every_recorded_frame(tmp_path: Path) -> None:
    path = record_small_run(tmp_path / "poses.rrd", full_body=False, flush_every=7)
    assert path is not None
    # nothing lost, whatever the flush boundaries
    assert rows_of(path, "/robot/body/torso_2", "Transform3D:translation") == 50


def test_a_failed_run_leaves_no_file(tmp_path: Path) -> None:
    path = tmp_path / "failed.rrd"
    rec = RunRecorder(path, foot_length=FOOT_LENGTH, foot_width=FOOT_WIDTH)
    rec.log_world(small_world())
    assert rec.part.exists()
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
    assert not path.with_name(path.name + ".part").exists()


def test_decimation_keeps_every_nth_tick(tmp_path: Path) -> None:
    path = tmp_path / "decimated.rrd"
    plan = small_plan(small_world())
    with RunRecorder(path, foot_length=FOOT_LENGTH, foot_width=FOOT_WIDTH, decimate=5) as rec:
        for k in range(1, 51):
            rec.log_tick(tick_at(0.01 * k, plan, False))
    assert rows_of(path, "/robot/com", "Points3D:positions") == 10


def test_the_adapted_timing_lane_records_the_phases_as_executed(tmp_path: Path) -> None:
    world = small_world()
    nominal = small_plan(world)
    # At 1.2 s (single support of step 1) the plan is adapted: step 2's double support shortens.
    adapted = nominal.with_step(2, t_ds=0.05)
    path = tmp_path / "timing.rrd"
    with RunRecorder(path, foot_length=FOOT_LENGTH, foot_width=FOOT_WIDTH, flush_every=13) as rec:
        rec.log_candidate_plan(nominal)
        for k in range(1, 201):
            t = 0.01 * k
            if k == 120:
                rec.log_plan(t, adapted, executed=2, adapted=range(2, 4))
            rec.log_tick(tick_at(t, nominal, False))
    times, _ = phase_changes(adapted)
    assert rows_of(path, "/timing/nominal", "StateChange:state") == len(phase_changes(nominal)[0])
    # every change up to 2 s, each once (the adaptation changes no phase at 1.2 s)
    assert rows_of(path, "/timing/adapted", "StateChange:state") == int(np.sum(times <= 2.0))
    assert rows_of(path, "/timing/bands/adapted", "LineStrips2D:strips") == 2


def test_phase_changes_follow_the_plan_conventions() -> None:
    plan = small_plan(small_world())
    times, states = phase_changes(plan)
    assert states[0] == "stand" and states[-1] == ""
    assert times[1] == pytest.approx(plan.t_init) and states[1] == "ds"
    assert states[2] == "ss" and times[2] == pytest.approx(plan.t_init + plan.steps[1].t_ds)
    assert states[-2] == "stand"  # the final standing phase
    assert times[-1] == pytest.approx(plan.duration)
    assert np.all(np.diff(times) > 0)
    for t0, s in zip(times[:-1], states[:-1], strict=True):
        if s in ("ds", "ss"):
            assert plan.phase_at(t0 + 1e-6).in_double_support == (s == "ds")


def test_bad_arguments_are_refused_with_the_bad_value(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="decimate"):
        RunRecorder(tmp_path / "x.rrd", foot_length=0.2, foot_width=0.1, decimate=0)
    with pytest.raises(InputError, match="foot_length"):
        RunRecorder(tmp_path / "x.rrd", foot_length=0.0, foot_width=0.1)
    with pytest.raises(InputError, match="face indices"):
        BodyMesh("b", np.zeros((3, 3)), np.array([[0, 1, 3]]))
    with RunRecorder(tmp_path / "y.rrd", foot_length=0.2, foot_width=0.1) as rec:
        plan = small_plan(small_world())
        with pytest.raises(InputError, match="executed"):
            rec.log_plan(0.0, plan, executed=len(plan.steps) + 1)
        with pytest.raises(InputError, match="quaternions"):
            rec.log_body_poses(0.0, ["a", "b"], np.zeros((2, 3)), np.zeros((3, 4)))


def test_importing_fapa_viz_does_not_import_rerun() -> None:
    code = (
        "import sys, fapa.viz, fapa.telemetry, fapa.plan\n"
        "fapa.viz.BodyMesh('b', [[0, 0, 0]] * 3, [[0, 1, 2]])\n"
        "assert 'rerun' not in sys.modules, 'rerun imported'\n"
        "fapa.viz.RunRecorder\n"
        "assert 'rerun' in sys.modules\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
