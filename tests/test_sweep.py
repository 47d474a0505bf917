import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fapa.cli import main
from fapa.errors import InputError
from fapa.sweep import (
    VOLATILE_COLUMNS,
    Bisection,
    bisection_state,
    expand_cases,
    load_spec,
    parse_spec,
    read_rows,
    run_sweep,
)

# Fake case runners (module level: the worker processes import them by reference).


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


def _spec(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _stable(rows):
    return sorted(
        ({k: v for k, v in r.items() if k not in VOLATILE_COLUMNS} for r in rows),
        key=lambda r: r["run_id"],
    )


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small spec, run once, uninterrupted, on the local pool."""
    tmp = tmp_path_factory.mktemp("reference")
    result = run_sweep(load_spec(_spec(tmp, SMALL)), tmp / "out", workers=2)
    assert result.new_runs == SMALL_RUNS and result.lost_runs == 0
    return result


def test_the_local_pool_records_every_run_with_a_unique_id_and_writes_the_summary(reference):
    rows = read_rows(reference.out)
    assert len(rows) == SMALL_RUNS == len({r["run_id"] for r in rows})
    assert {r["outcome"] for r in rows} <= {"completed", "infeasible"}
    assert all(r["stop_time"] == pytest.approx(5.51) for r in rows)
    md = (reference.out / "summary.md").read_text()
    assert "| azimuth [°] | direction | none |" in md
    assert len(reference.cases) == 3


def test_the_pool_and_a_dask_local_cluster_give_identical_rows(reference, tmp_path):
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        result = run_sweep(
            load_spec(_spec(tmp_path, SMALL)), tmp_path / "out", scheduler=cluster.scheduler_address
        )
    assert result.new_runs == SMALL_RUNS and result.lost_runs == 0
    assert _stable(read_rows(tmp_path / "out")) == _stable(read_rows(reference.out))


def test_a_killed_sweep_rerun_ends_with_exactly_the_rows_of_an_uninterrupted_one(
    reference, tmp_path, capsys
):
    spec = _spec(tmp_path, SMALL)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "fapa.cli", "sweep", str(spec), "--out", str(out)]
    proc = subprocess.Popen([*cmd, "--workers", "1", "--no-progress"], stdout=subprocess.DEVNULL)
    deadline = time.monotonic() + 120.0
    while len(list((out / "runs").glob("part-*.parquet"))) < 3:
        assert proc.poll() is None, "the sweep ended before it could be killed"
        assert time.monotonic() < deadline
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = len(read_rows(out))
    assert 3 <= before < SMALL_RUNS

    assert main(["sweep", str(spec), "--out", str(out), "--no-progress", "--plot"]) == 0
    printed = capsys.readouterr().out
    assert f"{SMALL_RUNS - before} runs made, {before} already recorded" in printed
    rows = read_rows(out)
    assert len(rows) == len({r["run_id"] for r in rows}) == SMALL_RUNS
    assert _stable(rows) == _stable(read_rows(reference.out))
    assert not list((out / "runs").glob(".*.tmp"))
    assert (out / "polar.png").is_file() and "plot: " in printed


def test_a_run_that_raises_hangs_or_dies_is_recorded_and_the_sweep_goes_on(tmp_path):
    spec = parse_spec(
        {
            "scenes": ["empty"],
            "directions": [[1, 0, 0]],
            "times": [4.5],
            "magnitudes": [0.0, 1.0, 2.0, 3.0, 4.0],
            "time_limit": 1.5,
        }
    )
    t0 = time.monotonic()
    result = run_sweep(spec, tmp_path / "out", workers=2, runner=fake_faults)
    assert time.monotonic() - t0 < 60.0
    by_m = {r["magnitude"]: r for r in read_rows(tmp_path / "out")}
    assert sorted(by_m) == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert by_m[0.0]["outcome"] == by_m[4.0]["outcome"] == "completed"
    assert by_m[1.0]["outcome"] == "error" and "RuntimeError: boom" in by_m[1.0]["reason"]
    assert by_m[2.0]["outcome"] == "timeout" and "1.5 s" in by_m[2.0]["reason"]
    assert by_m[3.0]["outcome"] == "error" and "exit code 7" in by_m[3.0]["reason"]
    assert not any(r["survived"] for m, r in by_m.items() if m in (1.0, 2.0, 3.0))
    (case,) = result.cases
    assert case.tolerated == 0.0 and case.failed_at == 1.0 and case.failed_outcome == "error"
    assert not case.monotone  # 4 survived above the first failure


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (SMALL.replace('["empty"]', '["empty", "moon"]'), "scenes[1]: unknown scene 'moon'"),
        (
            SMALL.replace("bisection = { lo = 0.0, hi = 16.0, tol = 4.0 }", "magnitudes = [2, -1]"),
            "magnitudes[1]: must be >= 0",
        ),
        (SMALL + "colour = 'red'\n", "unknown field(s) 'colour'"),
        (SMALL.replace("tol = 4.0", "tol = 4.0, step = 1"), "bisection: unknown field(s) 'step'"),
        (SMALL.replace("hi = 16.0", "hi = -1.0"), "bisection.hi: must be >= 0"),
        (SMALL.replace("times = [4.5]", "times = [20.0]"), "times[0]: a push at 20 s"),
        (SMALL + "plants = ['robby']\n", "plants[0]: unknown plant 'robby'"),
        (SMALL + "adapt = ['none', 'magic']\n", "adapt[1]: unknown adaptation 'magic'"),
        (
            SMALL.replace("times = [4.5]", "phases = [0.5]\nphase_step = 99"),
            "phase_step: scene 'empty' has footsteps 1..",
        ),
        (SMALL.replace("directions = [", "directions = [[0, 0, 0], "), "directions[0]: "),
        (SMALL + "seeds = [0, 1]\n", "seeds: with jitter = 0"),
        ("scenes = [", "not valid TOML"),
    ],
)
def test_a_bad_spec_exits_2_naming_the_field_before_anything_runs(tmp_path, capsys, text, message):
    spec = _spec(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert not out.exists()


def test_a_missing_spec_or_a_bad_worker_count_exits_2(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    spec = _spec(tmp_path, SMALL)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_bisection_converges_on_a_known_threshold_within_the_tolerance(tmp_path):
    spec = parse_spec(
        {
            "scenes": ["empty"],
            "directions": [[1, 0, 0]],
            "times": [4.5],
            "bisection": {"lo": 0.0, "hi": 40.0, "tol": 0.25},
        }
    )
    result = run_sweep(spec, tmp_path / "out", workers=1, runner=fake_threshold)
    (case,) = result.cases
    assert case.tolerated is not None and case.failed_at is not None
    assert case.tolerated < 7.3 <= case.failed_at
    assert case.failed_at - case.tolerated <= 0.25
    assert case.runs == result.new_runs == Bisection(0.0, 40.0, 0.25).max_runs == 10


def test_a_bisection_replays_the_same_sequence_from_any_prefix_of_its_runs():
    b = Bisection(0.0, 40.0, 0.25)
    known: dict[float, bool] = {}
    sequence = []
    while (m := bisection_state(b, known).next) is not None:
        sequence.append(m)
        known[m] = m < 7.3
    for k in range(len(sequence)):
        prefix = {m: known[m] for m in sequence[:k]}
        assert bisection_state(b, prefix).next == sequence[k]
        assert bisection_state(b, prefix).remaining >= len(sequence) - k
    final = bisection_state(b, known)
    assert final.next is None and final.lo < 7.3 <= final.hi
    assert bisection_state(b, {0.0: False}).next is None  # lo fails: nothing tolerated
    assert bisection_state(b, {0.0: True, 40.0: True}).lo == 40.0


def test_on_the_empty_scene_the_threshold_at_4_5_s_lies_between_2_and_15_6(tmp_path):
    spec = parse_spec(
        {
            "scenes": ["empty"],
            "directions": [[-2, -1, 0]],
            "times": [4.5],
            "bisection": {"lo": 2.0, "hi": 15.6, "tol": 1.0},
            "settle": 1.0,
        }
    )
    result = run_sweep(spec, tmp_path / "out", workers=1)
    (case,) = result.cases
    assert case.tolerated is not None and case.tolerated >= 2.0  # 2 is recovered
    assert case.failed_at is not None and case.failed_at <= 15.6  # 15.6 is not
    assert case.failed_outcome == "infeasible"
    assert case.failed_at - case.tolerated <= 1.0


def test_directions_phases_seeds_and_settle_expand_into_cases():
    base = {"scenes": ["empty"], "magnitudes": [1.0]}
    cases = expand_cases(parse_spec({**base, "directions": 16, "times": [4.5]}))
    assert [round(c.azimuth_deg, 6) for c in cases] == [22.5 * k for k in range(16)]
    assert all(math.isclose(math.hypot(*c.direction), 1.0) for c in cases)

    phased = expand_cases(
        parse_spec({**base, "directions": 1, "phases": [0.0, 0.25, 0.5], "phase_step": 4})
    )
    assert [c.t_push for c in phased] == [4.0, 4.25, 4.5]  # t_s^4 = 4 s, step of 1 s

    seeded = expand_cases(
        parse_spec({**base, "directions": 1, "times": [4.5], "seeds": [0, 1, 2], "jitter": 0.05})
    )
    offsets = [c.t_push - 4.5 for c in seeded]
    assert offsets[0] == 0.0 and all(0 < abs(o) <= 0.05 for o in offsets[1:])
    assert len({c.case_id for c in seeded}) == 3

    whole = expand_cases(parse_spec({**base, "directions": 1, "times": [4.5], "settle": False}))
    assert whole[0].stop_time is None
    late = expand_cases(parse_spec({**base, "directions": 1, "times": [14.0]}))
    assert late[0].stop_time is None  # 14.01 + 3 is past the plan's end (15.4 s)


def test_run_ids_are_stable_and_differ_by_case_and_magnitude():
    spec = parse_spec({"scenes": ["empty"], "directions": 2, "times": [4.5], "magnitudes": [1.0]})
    a, b = expand_cases(spec)
    again = expand_cases(spec)[0]
    assert a.run_id(1.0) == again.run_id(1.0) and a.case_id == again.case_id
    assert len({a.run_id(1.0), a.run_id(2.0), b.run_id(1.0)}) == 3
    assert a.config(2.0).pushes[0].magnitude == 2.0 and a.config(2.0).duration == 7.51


def test_plots_are_polar_per_push_time_and_a_phase_heatmap(tmp_path, capsys):
    spec = _spec(
        tmp_path,
        """
scenes = ["empty", "two-patches"]
adapt = ["none"]
directions = 4
phases = [0.0, 0.5]
phase_step = 4
magnitudes = [5.0, 10.0]
""",
    )
    out = tmp_path / "out"
    run_sweep(load_spec(spec), out, workers=2, runner=fake_threshold)
    assert main(["plot", str(out)]) == 0
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert "heatmap-phase.png" in pngs and len([p for p in pngs if p.startswith("polar-")]) == 2
    assert all((out / p).stat().st_size > 10_000 for p in pngs)
    capsys.readouterr()
    assert main(["plot", str(tmp_path / "empty")]) == 2
    assert "no sweep results" in capsys.readouterr().err


def test_a_second_sweep_on_the_same_folder_is_refused_while_one_runs(tmp_path):
    import fcntl

    out = tmp_path / "out"
    out.mkdir()
    spec = parse_spec({"scenes": ["empty"], "directions": 1, "times": [4.5], "magnitudes": [1.0]})
    with open(out / ".lock", "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        with pytest.raises(InputError, match="another sweep"):
            run_sweep(spec, out, workers=1, runner=fake_threshold)
