"""Tests of fapa.sweep.runner: runs on the local pool and Dask, resume after a kill, faults, the lock."""

import signal
import subprocess
import sys
import time

import pytest
from sweeps import SMALL, SMALL_RUNS, fake_faults, fake_threshold, spec_file, stable_rows

from fapa.cli import main
from fapa.errors import InputError
from fapa.sweep import load_spec, parse_spec, read_rows, run_sweep


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small spec, run once, uninterrupted, on the local pool."""
    tmp = tmp_path_factory.mktemp("reference")
    result = run_sweep(load_spec(spec_file(tmp, SMALL)), tmp / "out", workers=2)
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
            load_spec(spec_file(tmp_path, SMALL)),
            tmp_path / "out",
            scheduler=cluster.scheduler_address,
        )
    assert result.new_runs == SMALL_RUNS and result.lost_runs == 0
    assert stable_rows(read_rows(tmp_path / "out")) == stable_rows(read_rows(reference.out))


def test_a_killed_sweep_rerun_ends_with_exactly_the_rows_of_an_uninterrupted_one(
    reference, tmp_path, capsys
):
    spec = spec_file(tmp_path, SMALL)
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
    assert stable_rows(rows) == stable_rows(read_rows(reference.out))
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


def test_a_missing_spec_or_a_bad_worker_count_exits_2(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    spec = spec_file(tmp_path, SMALL)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_second_sweep_on_the_same_folder_is_refused_while_one_runs(tmp_path):
    import fcntl

    out = tmp_path / "out"
    out.mkdir()
    spec = parse_spec({"scenes": ["empty"], "directions": 1, "times": [4.5], "magnitudes": [1.0]})
    with open(out / ".lock", "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        with pytest.raises(InputError, match="another sweep"):
            run_sweep(spec, out, workers=1, runner=fake_threshold)
