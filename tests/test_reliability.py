"""The outcome contract under bad input and faults, case by case, through the ``fapa`` command.

Every bad input exits 2 with one line naming the problem, no traceback,
nothing written and within a bounded time; every fault (a signal, a full
disk, a corrupt sweep folder, a scheduler that is not one) leaves the
outputs as they were or complete. The time bounds are generous: they catch
hangs and runaway work, not slowness.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from helpers import walk_scene

T = ["run", "--plant", "template", "--scene", "empty", "--adapt", "none"]
"""The template run: the cheapest real run."""
S = [*T[:4], "s.toml", *T[5:]]
"""The template run on the scene file ``s.toml``."""
TALOS = [*T[:2], "talos", *T[3:]]
"""The same run on Talos (refused before the model is built)."""
BOUND = 30.0
"""Wall time a refused command may take at most [s] (a loaded machine included)."""

GOOD_WALK = walk_scene(1.0, block=(1.5, 6.0))
"""A 1 m walk on a 6 m × 3 m block."""
GOOD_SPEC = (Path(__file__).parents[1] / "experiments" / "sweeps" / "smoke.toml").read_text()
"""The smallest valid sweep spec (2 runs)."""


def fapa(args, cwd, timeout=120.0, **kw):
    """Run the command; (process, wall time [s])."""
    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "fapa.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        **kw,
    )
    return r, time.monotonic() - t0


def snapshot(folder: Path) -> dict[str, str]:
    """Every file under folder (hidden ones included) with the hash of its content."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def assert_refused(r, wall, message):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("fapa: error: "), r.stderr
    assert message in last, last
    assert wall < BOUND, wall


def _scene(text):
    return lambda d: (d / "s.toml").write_text(text)


def _bytes(name, data):
    return lambda d: (d / name).write_bytes(data)


def _walk(**changes):
    text = GOOD_WALK
    for k, v in changes.items():
        key = f"{k} = "
        if key in text:
            start = text.index(key)
            end = text.index("\n", start)
            text = text[:start] + f"{k} = {v}" + text[end:]
        else:
            text += f"{k} = {v}\n"
    return _scene(text)


def _spec(text):
    return lambda d: (d / "spec.toml").write_text(text)


SWEEP = ["sweep", "spec.toml", "--out", "o"]
"""The sweep of ``spec.toml`` into the folder ``o``."""


def _sweep_case(name, message, spec=GOOD_SPEC, options=()):
    """(id, setup, arguments, message) of a sweep of ``spec`` with more ``options``."""
    return (name, _spec(spec), [*SWEEP, *options], message)


LONG_NAME = "a" * 300
# (id, setup of the working folder, arguments, text of the error line)
CASES = [
    # run options
    ("huge duration", None, [*T, "--duration", "1e9", "--rrd", "r.rrd"], "duration"),
    ("nan duration", None, [*T, "--duration", "nan", "--no-rrd"], "duration"),
    ("zero duration", None, [*T, "--duration", "0", "--no-rrd"], "duration"),
    ("duration under a tick", None, [*T, "--duration", "1e-300", "--no-rrd"], "duration"),
    ("scene name too long", None, [*T[:4], "s" * 300, *T[5:]], "unknown scene"),
    ("summary is a folder", lambda d: (d / "f").mkdir(), [*T, "--summary", "f"], "is a folder"),
    ("summary under a file", _bytes("x", b"1"), [*T, "--summary", "x/s.json"], "not a folder"),
    ("summary in /proc", None, [*T, "--no-rrd", "--summary", "/proc/fapa/s.json"], "/proc"),
    ("summary name too long", None, [*T, "--no-rrd", "--summary", LONG_NAME], "longer than"),
    ("rrd is the summary", None, [*T, "--rrd", "o.x", "--summary", "o.x"], "same file as --rrd"),
    (
        "summary is the scene",
        _scene(GOOD_WALK),
        [*S, "--summary", "s.toml"],
        "same file as the scene",
    ),
    ("push starting with -", None, [*T, "--push", "-1:5:1,0,0"], "OPTION=VALUE"),
    ("negative push time", None, [*T, "--push=-1:5:1,0,0"], "start time"),
    ("push after the plan", None, [*T, "--push", "100:5:1,0,0"], "after the run ends"),
    (
        "push after duration",
        None,
        [*T, "--duration", "2", "--push", "3:5:1,0,0"],
        "after the run ends",
    ),
    ("huge push", None, [*T, "--push", "1:1e300:1,0,0"], "magnitude"),
    ("nan push", None, [*T, "--push", "1:nan:1,0,0"], "finite"),
    ("zero push direction", None, [*T, "--push", "1:1:0,0,0"], "not be zero"),
    ("push too long", None, [*T, "--push", "1:1:1,0,0:1e9"], "duration"),
    ("empty plant", None, [*T, "--plant", ""], "--plant: empty"),
    ("empty scene", None, [*T, "--scene", ""], "--scene: empty"),
    ("empty robot", None, [*T, "--robot", ""], "--robot: empty"),
    ("unknown plant", None, [*T, "--plant", "robby"], "available"),
    ("rrd and no-rrd", None, [*T, "--rrd", "x", "--no-rrd"], "not allowed with"),
    ("push and no-push", None, [*T, "--push", "1:1:1,0,0", "--no-push"], "contradicts"),
    ("solver without FAPA", None, [*T, "--fapa-solver", "bogus"], "--adapt none"),
    (
        "unknown FAPA solver",
        None,
        [*T[:6], "v-fapa", "--fapa-solver", "bogus"],
        "available",
    ),
    ("unknown MPC solver", None, [*T, "--mpc-solver", "bogus"], "available"),
    ("sensing on the template", None, [*T, "--sensing", "noisy"], "no sensors"),
    ("seed on the template", None, [*T, "--seed", "3"], "no sensors"),
    ("unknown sensing", None, [*TALOS, "--sensing", "bogus"], "available"),
    ("seed without noise", None, [*TALOS, "--sensing", "ideal", "--seed", "3"], "noisy sensing"),
    (
        "negative seed",
        None,
        [*TALOS, "--sensing", "noisy", "--seed", "-1"],
        "seed",
    ),
    ("connect: bad scheme", None, [*T, "--connect", "http://127.0.0.1:9876/proxy"], "scheme"),
    (
        "connect: bad port",
        None,
        [*T, "--connect", "rerun+http://127.0.0.1:99999/proxy"],
        "--connect",
    ),
    (
        "connect: nobody there",
        None,
        [*T, "--connect", "rerun+http://127.0.0.1:1/proxy"],
        "no rerun viewer",
    ),
    ("serve: bad port", None, [*T, "--serve", "127.0.0.1:0"], "--serve"),
    ("web port without serve", None, [*T, "--web-port", "8000"], "only with --serve"),
    # scene files
    (
        "scene not UTF-8",
        _bytes("s.toml", b"\xff\xfe[[blocks]]"),
        S,
        "not UTF-8",
    ),
    (
        "scene is a folder",
        lambda d: (d / "d.toml").mkdir(),
        [*T[:4], "d.toml", *T[5:]],
        "is a folder",
    ),
    ("scene not TOML", _scene("x = ["), S, "not valid TOML"),
    (
        "footsteps not a list",
        _scene(GOOD_WALK.split("[plan]")[0] + "[plan]\nfootsteps = 5\n"),
        S,
        "footsteps",
    ),
    (
        "waypoint at 1e300",
        _walk(waypoints="[[0.0, 0.0], [1e300, 0.0]]"),
        S,
        "waypoints[1].x",
    ),
    (
        "nan waypoint",
        _walk(waypoints="[[0.0, 0.0], [nan, 0.0]]"),
        S,
        "finite",
    ),
    ("tiny step length", _walk(step_length="1e-7"), S, "step_length"),
    ("huge final stand", _walk(final_stand="1e9"), S, "final_stand"),
    ("negative t_init", _walk(t_init="-1.0"), S, "t_init"),
    (
        "huge block",
        _scene(GOOD_WALK.replace("lx = 6.0", "lx = 1e300")),
        S,
        "lx",
    ),
    (
        "string block size",
        _scene(GOOD_WALK.replace("lx = 6.0", 'lx = "big"')),
        S,
        "lx",
    ),
    (
        "too many footsteps",
        _walk(waypoints="[[0.0, 0.0], [300.0, 0.0]]"),
        S,
        "max_footsteps = 1203",
    ),
    (
        "max_footsteps too big",
        _walk(max_footsteps="10000000"),
        S,
        "max_footsteps",
    ),
    # sweep specs and options
    (
        "spec not UTF-8",
        _bytes("spec.toml", b"scenes = [\xff]"),
        SWEEP,
        "not UTF-8",
    ),
    _sweep_case(
        "a million directions",
        "directions",
        GOOD_SPEC.replace("directions = 2", "directions = 1000000"),
    ),
    _sweep_case(
        "bisection tol 1e-300",
        "bisection.tol",
        GOOD_SPEC.replace("magnitudes = [1.0]", "bisection = { lo = 0.0, hi = 1.0, tol = 1e-300 }"),
    ),
    _sweep_case(
        "too many runs",
        "max_runs",
        GOOD_SPEC.replace("directions = 2", "directions = 360").replace(
            "magnitudes = [1.0]", "magnitudes = [" + ", ".join(str(m) for m in range(40)) + "]"
        ),
    ),
    _sweep_case(
        "huge seed", "seeds[1]", GOOD_SPEC + "jitter = 0.1\nseeds = [0, 99999999999999999]\n"
    ),
    _sweep_case("no workers", "--workers", options=("--workers", "0")),
    _sweep_case("a thousand workers", "--workers", options=("--workers", "1000")),
    (
        "out is a file",
        lambda d: (_spec(GOOD_SPEC)(d), (d / "o").write_text("x")),
        SWEEP,
        "is a file",
    ),
    _sweep_case(
        "scheduler: malformed", "--scheduler", options=("--scheduler", "http://127.0.0.1:8786")
    ),
    _sweep_case(
        "scheduler: closed port", "cannot connect", options=("--scheduler", "tcp://127.0.0.1:1")
    ),
    ("plot: not a sweep folder", lambda d: (d / "o").mkdir(), ["plot", "o"], "no sweep results"),
]


@pytest.mark.parametrize(
    ("setup", "args", "message"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(
    tmp_path, monkeypatch, capsys, setup, args, message
):
    from fapa.cli import main

    if setup is not None:
        setup(tmp_path)
    monkeypatch.chdir(tmp_path)
    before = snapshot(tmp_path)
    t0 = time.monotonic()
    code = main(args)
    wall = time.monotonic() - t0
    err = capsys.readouterr().err
    assert_refused(subprocess.CompletedProcess(args, code, "", err), wall, message)
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize(
    "case", ["huge duration", "summary in /proc", "scene not UTF-8", "a million directions"]
)
def test_bad_input_through_the_console_script(tmp_path, case):
    """The same contract in a process of its own (what a user runs)."""
    _, setup, args, message = next(c for c in CASES if c[0] == case)
    if setup is not None:
        setup(tmp_path)
    before = snapshot(tmp_path)
    r, wall = fapa(args, tmp_path, timeout=BOUND + 30.0)
    assert_refused(r, wall, message)
    assert snapshot(tmp_path) == before


ROBOT = """
description = "test robot"
mass = 1.0

[foot]
length = 0.20
width = 0.10

[gait]
com_height = 0.756944
kinematic_region = [[0.28, 0.13], [0.2, 0.43], [-0.12, 0.43], [-0.2, 0.13]]
"""


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("com_height = 0.756944", "com_height = 0", "com_height"),
        ("com_height = 0.756944", "com_height = -1.0", "com_height"),
        ("com_height = 0.756944", 'com_height = "tall"', "com_height"),
        ("com_height = 0.756944", "com_height = 1e300", "com_height"),
        ("mass = 1.0", 'mass = "heavy"', "mass"),
        ("mass = 1.0", "mass = -5.0", "mass"),
        ("length = 0.20", "length = 0", "length"),
        ("kinematic_region = [[0.28", 'kinematic_region = "abc"\nx = [[0.28', "kinematic_region"),
        ("[-0.2, 0.13]]", "[-0.2, 0.13], [0.28, 0.13]]", "coincide"),  # repeated vertex
        ("[[0.28, 0.13], [0.2, 0.43]", "[[0.28, 0.13], [0.28, 0.13]", "coincide"),
        (
            "[[0.28, 0.13], [0.2, 0.43], [-0.12, 0.43], [-0.2, 0.13]]",
            "[[0.0, 0.1], [0.1, 0.2], [0.2, 0.3]]",
            "convex",
        ),
        (
            "[[0.28, 0.13], [0.2, 0.43], [-0.12, 0.43], [-0.2, 0.13]]",
            "[[-0.2, 0.13], [-0.12, 0.43], [0.2, 0.43], [0.28, 0.13]]",
            "counter-clockwise",
        ),
        ("mass = 1.0", "mass = 1.0\nwheels = 4", "wheels"),
        ("[gait]", "[gait.bounds]\nt_ds_min = 0.6\nt_ds_max = 0.5\n[gait]", "t_ds_min"),
        ("description = ", "\xff = 1\ndescription = ", "not UTF-8"),
    ],
    ids=[
        "com_height 0",
        "com_height < 0",
        "com_height string",
        "com_height 1e300",
        "mass string",
        "mass < 0",
        "foot length 0",
        "region a string",
        "region repeats a vertex",
        "region with a zero edge",
        "region degenerate",
        "region clockwise",
        "unknown field",
        "bounds min > max",
        "not UTF-8",
    ],
)
def test_a_bad_robot_file_exits_2_naming_the_field(
    tmp_path, monkeypatch, capsys, old, new, message
):
    import fapa.robot
    from fapa.cli import main

    robots = tmp_path / "robots"
    (robots / "bad").mkdir(parents=True)
    text = ROBOT.replace(old, new)
    assert text != ROBOT
    data = text.encode("latin-1") if "\xff" in text else text.encode()
    (robots / "bad" / "robot.toml").write_bytes(data)
    (robots / "template").mkdir()
    (robots / "template" / "robot.toml").write_text(ROBOT)
    monkeypatch.setattr(fapa.robot, "robots_dir", lambda: robots)
    monkeypatch.chdir(tmp_path)
    before = snapshot(tmp_path)
    assert main([*T, "--robot", "bad", "--no-rrd"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fapa: error: ") and message in err[0], err
    assert snapshot(tmp_path) == before


# ---------------------------------------------------------------------------- faults


def _wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_mid_run_removes_the_temporary_and_keeps_the_old_recording(tmp_path, sig):
    (tmp_path / "r.rrd").write_bytes(b"the previous recording")
    proc = subprocess.Popen(
        [sys.executable, "-m", "fapa.cli", *T, "--duration", "60", "--rrd", "r.rrd"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _wait_for(lambda: list(tmp_path.glob(".r.rrd.*.part")), 60.0, "the recording's temporary")
        time.sleep(0.3)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30.0)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "fapa: interrupted"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.rrd"]
    assert (tmp_path / "r.rrd").read_bytes() == b"the previous recording"


def _limit_file_size():
    resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG)


def test_a_recording_that_fails_still_writes_the_summary_and_says_so(tmp_path):
    """A full disk, as a file-size limit: the recording fails, the summary says so, exit 1."""
    (tmp_path / "r.rrd").write_bytes(b"old")
    r, _ = fapa(
        [*T, "--duration", "5", "--rrd", "r.rrd", "--summary", "s.json"],
        tmp_path,
        preexec_fn=_limit_file_size,
    )
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("fapa: the recording failed: ")
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["outcome"] == "completed" and s["rrd"] is None and s["recording_error"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.rrd", "s.json"]
    assert (tmp_path / "r.rrd").read_bytes() == b"old"


def test_an_error_outcome_exits_0_with_a_note_and_no_mujoco_log_file(tmp_path):
    """A 1e6 m/s² push makes Talos's physics diverge: a recorded ``error`` outcome."""
    r, _ = fapa(
        [
            "run",
            "--plant",
            "talos",
            "--scene",
            "empty",
            "--adapt",
            "none",
            "--push",
            "1.0:1e6:1,0,0",
            "--duration",
            "1.5",
            "--no-rrd",
            "--summary",
            "s.json",
        ],
        tmp_path,
        timeout=600.0,
    )
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert r.stdout.startswith("error: t=1.0")
    assert r.stderr.strip().splitlines()[-1].startswith("fapa: the run ended in error: ")
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["outcome"] == "error" and "diverged" in s["reason"] and "by t = 1.01" in s["reason"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]  # no MUJOCO_LOG.TXT


def test_two_runs_writing_the_same_recording_leave_a_complete_one(tmp_path):
    args = [sys.executable, "-m", "fapa.cli", *T, "--duration", "3", "--rrd", "r.rrd"]
    procs = [
        subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        for _ in range(2)
    ]
    for p in procs:
        p.communicate(timeout=300)
        assert p.returncode == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.rrd"]
    rerun = Path(sys.executable).with_name("rerun")
    cmd = [str(rerun)] if rerun.exists() else [sys.executable, "-m", "rerun"]
    v = subprocess.run(
        [*cmd, "rrd", "verify", "r.rrd"], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert v.returncode == 0, v.stderr


# ---------------------------------------------------------------------------- sweeps


@pytest.fixture(scope="module")
def good_sweep(tmp_path_factory):
    """A finished two-run sweep folder (fake runner: no simulation)."""
    from sweeps import fake_threshold

    from fapa.sweep import parse_spec, run_sweep

    out = tmp_path_factory.mktemp("sweep") / "o"
    spec = parse_spec({"scenes": ["empty"], "directions": 2, "times": [4.5], "magnitudes": [1.0]})
    result = run_sweep(spec, out, workers=1, runner=fake_threshold)
    assert result.new_runs == 2
    return spec, out


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


@pytest.mark.parametrize("damage", ["truncated", "empty", "garbage", "other schema"])
def test_a_corrupt_part_file_is_set_aside_and_run_again(tmp_path, good_sweep, damage):
    import pyarrow as pa
    import pyarrow.parquet as pq
    from sweeps import fake_threshold

    from fapa.sweep import read_rows, run_sweep
    from fapa.sweep.plots import plot_sweep

    spec, src = good_sweep
    out = _copy(src, tmp_path / "o")
    part = sorted((out / "runs").glob("part-*.parquet"))[0]
    data = part.read_bytes()
    if damage == "truncated":
        part.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        part.write_bytes(b"")
    elif damage == "garbage":
        part.write_bytes(os.urandom(len(data)))
    else:
        pq.write_table(pa.table({"run_id": [part.stem[5:]], "x": [1.0]}), part)
    assert len(read_rows(out)) == 1  # reported and skipped: the folder stays readable
    plot_sweep(out)  # fapa plot works on the rest
    sweep_json = (out / "sweep.json").read_bytes()
    result = run_sweep(spec, out, workers=1, runner=fake_threshold)
    assert (result.new_runs, result.reused_runs) == (1, 1)
    assert (out / "runs" / "corrupt" / part.name).is_file()
    assert len(read_rows(out)) == 2
    assert (out / "sweep.json").read_bytes() == sweep_json


def _garbage_server():
    """A TCP service on 127.0.0.1 that is not a Dask scheduler: it answers with noise."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)

    def serve():
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            with conn:
                try:
                    conn.sendall(b"\xff" * 64 + b"HTTP/1.0 200 OK\r\n\r\n")
                    conn.recv(1024)
                    time.sleep(10.0)
                except OSError:
                    pass

    threading.Thread(target=serve, daemon=True).start()
    return srv


@pytest.mark.parametrize("where", ["closed port", "not Dask"])
def test_a_bad_scheduler_is_refused_in_time_and_leaves_a_good_folder_alone(
    tmp_path, good_sweep, where
):
    _, src = good_sweep
    out = _copy(src, tmp_path / "o")
    (tmp_path / "spec.toml").write_text(
        GOOD_SPEC.replace("magnitudes = [1.0]", "magnitudes = [2.0]")
    )
    srv = _garbage_server() if where == "not Dask" else None
    port = srv.getsockname()[1] if srv is not None else 1
    before = snapshot(out)
    try:
        r, wall = fapa(
            [
                "sweep",
                "spec.toml",
                "--out",
                "o",
                "--scheduler",
                f"tcp://127.0.0.1:{port}",
                "--scheduler-timeout",
                "3",
            ],
            tmp_path,
            timeout=60.0,
        )
    finally:
        if srv is not None:
            srv.close()
    assert_refused(r, wall, "127.0.0.1")
    assert wall < 3.0 + 25.0
    assert snapshot(out) == before  # sweep.json and the runs untouched
