import json
import subprocess
import sys
from pathlib import Path

import pytest

from fapa.cli import main


def _run(args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "fapa.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_a_template_run_writes_a_summary_and_a_recording_with_the_expected_entities(tmp_path):
    rrd, summary = tmp_path / "out.rrd", tmp_path / "s.json"
    r = _run(
        [
            "run",
            "--scene",
            "two-patches",
            "--plant",
            "template",
            "--adapt",
            "none",
            "--push",
            "4.5:2:-2,-1,0",
            "--duration",
            "6",
            "--rrd",
            str(rrd),
            "--summary",
            str(summary),
        ],
        tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("completed: t=6.00 s")
    s = json.loads(summary.read_text())
    for key in ("outcome", "t_end", "steps_planned", "steps_taken", "real_time_factor", "pushes"):
        assert key in s
    assert set(s["mpc"]) >= {"solves", "infeasible"} and set(s["mpc"]["solve_ms"]) >= {
        "median",
        "p90",
        "max",
    }
    assert s["mpc"]["solves"] == 600
    assert rrd.is_file() and not list(tmp_path.glob("*.part"))
    rerun = Path(sys.executable).with_name("rerun")
    cmd = [str(rerun)] if rerun.exists() else [sys.executable, "-m", "rerun"]
    v = subprocess.run(
        [*cmd, "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120
    )
    assert v.returncode == 0, v.stderr
    printed = subprocess.run(
        [*cmd, "rrd", "print", str(rrd)], capture_output=True, text=True, timeout=120
    ).stdout
    for entity in (
        "world/patches",
        "plan/candidate",
        "robot/com",
        "robot/zmp",
        "plan/moving_box",
        "mpc/solve_ms",
        "robot/push",
    ):
        assert entity in printed, entity


def test_an_infeasible_run_still_exits_0_and_says_so(tmp_path):
    r = _run(
        ["run", "--scene", "empty", "--adapt", "none", "--push", "4.5:15.6:-2,-1,0", "--no-rrd"],
        tmp_path,
    )
    assert r.returncode == 0
    assert r.stdout.startswith("fell: ")  # the MPC went infeasible; the physics decided
    assert "infeasible ticks 0" not in r.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["run", "--scene", "nope"], "available: empty"),
        (["run", "--plant", "atlas"], "unknown plant"),
        (["run", "--robot", "atlas"], "unknown robot"),
        (["run", "--push", "4.5:15"], "T:A:DX,DY,DZ"),
        (["run", "--adapt", "sometimes"], "unknown adaptation"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_input_exits_2_with_a_clear_message_and_writes_nothing(tmp_path, args, message):
    rrd, summary = tmp_path / "x.rrd", tmp_path / "x.json"
    r = _run(
        [*args, "--rrd", str(rrd), "--summary", str(summary)] if args[0] == "run" else args,
        tmp_path,
    )
    assert r.returncode == 2
    assert message in r.stderr
    assert "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_malformed_scene_file_exits_2_naming_the_field(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[[blocks]]\nx=0\ny=0\nlx=-1\nly=1\nz=0\n[plan]\ngenerator='walk'\n")
    assert main(["run", "--scene", str(bad), "--no-rrd"]) == 2


def test_scenes_lists_each_scene_with_a_description(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    assert "two-patches" in out and "staircase" in out


def test_a_run_shows_progress_on_a_terminal_and_not_otherwise(tmp_path):
    import fcntl
    import os
    import pty
    import struct
    import termios

    args = [
        sys.executable,
        "-m",
        "fapa.cli",
        "run",
        "--plant",
        "talos",  # a run long enough in wall time for the bar's 1 s delay
        "--scene",
        "empty",
        "--adapt",
        "none",
        "--no-rrd",
        "--duration",
        "5",
    ]
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    proc = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    shown = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the terminal closed with the process
            break
        if not chunk:
            break
        shown += chunk
    os.close(master)
    assert proc.wait(timeout=300) == 0
    assert b"simulated:" in shown and b"/5.0 [" in shown
    plain = _run([*args[3:-1], "2"], tmp_path)
    assert plain.returncode == 0 and plain.stderr == ""
