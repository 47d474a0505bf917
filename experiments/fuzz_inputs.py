"""Fuzz the ``fapa`` command with bad input and faults, and count contract violations.

    python experiments/fuzz_inputs.py                 # every case, 2 at a time
    python experiments/fuzz_inputs.py --jobs 4 --only scene --show-failures

Each case runs the command in a process of its own, in a fresh folder, as a
user would, and is judged against the outcome contract (README, "Outcome
contract"): a bad input exits 2 with one ``fapa: error:`` line and leaves the
folder as it was; a fault leaves every output complete or as it was. Classes
of cases: run options (every numeric option × non-numbers, NaN, ±inf, 0,
negatives, 1e±300, empty strings; output paths: folders, paths under files,
/proc, long names, clashes with each other and with inputs), scene files
(every field × bad values and types, removed fields, non-UTF-8, truncated,
huge), robot files (the same, on a copy of the template robot in a folder
given to the command), sweep specs (every field, run-count and bisection
bounds, schedulers that are closed or not Dask on 127.0.0.1), sweep folders
(corrupt part files) and signals during a run.

Printed figures: cases, and per verdict ``traceback`` (a Python traceback on
stderr), ``hang`` (no exit within the case's time limit), ``wrong exit``,
``written`` (a file left, clobbered or partial), ``accepted`` (nonsense that
ran with exit 0); the number of cases that kept the contract.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from fapa.resources import robots_dir, scenes_dir

T = ["run", "--plant", "template", "--scene", "empty", "--adapt", "none", "--no-rrd"]
BAD_NUMBERS = ["nan", "inf", "-inf", "-1", "0", "1e300", "-1e300", "1e-300", "abc", ""]
BAD_TOML_VALUES = [
    "nan",
    "inf",
    "-inf",
    "-1.0",
    "0",
    "1e300",
    "1e-300",
    '"abc"',
    "true",
    "[]",
    "{}",
]
PI = 3.141592653589793
RANGES = {
    # the documented ranges (README, "Input ranges"): key -> (lo, hi, lo open, integer)
    "x": (-1000, 1000, False, False),
    "y": (-1000, 1000, False, False),
    "z": (-1000, 1000, False, False),
    "lx": (0, 2000, True, False),
    "ly": (0, 2000, True, False),
    "yaw": (-2 * PI, 2 * PI, False, False),
    "step_length": (0.01, 2, False, False),
    "step_width": (0.01, 2, False, False),
    "t_ds": (0, 10, True, False),
    "t_ss": (0, 10, True, False),
    "t_init": (0, 60, False, False),
    "final_stand": (0, 60, False, False),
    "max_footsteps": (3, 100_000, False, True),
    "mass": (0, 1000, True, False),
    "length": (0.01, 1, False, False),
    "width": (0.01, 1, False, False),
    "com_height": (0.1, 3, False, False),
    "swing_height": (0, 0.5, False, False),
    "dz_min": (-1, 0.1, False, False),
    "dz_max": (-0.1, 1, False, False),
    "dtheta_min": (-PI, 0.4, False, False),
    "t_ds_min": (0, 0.5, True, False),
    "t_ss_max": (0.5, 10, False, False),
    "directions": (1, 360, False, True),
    "push_duration": (0, 10, True, False),
    "jitter": (0, 60, False, False),
    "time_limit": (0, 86400, True, False),
    "settle": (0, 3600, False, False),
    "max_runs": (2, 1_000_000, False, True),
}
"""A value outside its range must be refused; inside, the command may run (or refuse it
for what it does to the plan, e.g. a block that leaves a footstep off the terrain)."""


def expectation(key: str, value: str | None) -> str:
    """ "refuse" or "any" for ``key = value`` in a file (None: the field removed)."""
    if key == "rrd" and value in ("true", "false"):
        return "any"
    if value is None or key not in RANGES:
        return "refuse"
    lo, hi, lo_open, integer = RANGES[key]
    try:
        x = int(value) if integer else float(value)
    except ValueError:
        return "refuse"
    if value in ("nan", "inf", "-inf") or (integer and "." in value):
        return "refuse"
    inside = (x > lo if lo_open else x >= lo) and x <= hi
    return "any" if inside else "refuse"


HARNESS = (
    "import sys; from pathlib import Path; import fapa.robot as r; "
    "r.robots_dir = lambda: Path(sys.argv[1]); from fapa.cli import main; "
    "sys.exit(main(sys.argv[2:]))"
)
"""Runs the command with the robots of the folder given first (for robot-file cases)."""


@dataclass
class Case:
    """One case: the command, how to set up its folder, what is expected of it."""

    group: str
    name: str
    args: list[str]
    setup: Callable[[Path], None] | None = None
    expect: str = "refuse"  # refuse: exit 2, nothing written; any: that or exit 0
    timeout: float = 60.0
    robots: bool = False
    check: Callable[[Path, subprocess.CompletedProcess[str]], str | None] | None = None
    during: Callable[[subprocess.Popen[str], Path], None] | None = None
    keep: set[str] = field(default_factory=set)


def snapshot(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and "robots" not in p.parts
    }


def text_file(name: str, text: str | bytes) -> Callable[[Path], None]:
    def setup(d: Path) -> None:
        data = text.encode() if isinstance(text, str) else text
        (d / name).write_bytes(data)

    return setup


def replace_line(text: str, key: str, value: str | None) -> str:
    """``key = ...`` set to value (None: the line removed); appended to the first table if absent."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.split("=")[0].strip() == key:
            if value is None:
                del lines[i]
            else:
                lines[i] = f"{key} = {value}"
            return "\n".join(lines) + "\n"
    return text + f"{key} = {value}\n" if value is not None else text


# ----------------------------------------------------------------------------- cases


def run_option_cases() -> list[Case]:
    cases = []
    for opt in ("--duration", "--seed", "--web-port"):
        for v in BAD_NUMBERS:
            cases.append(Case("options", f"{opt} {v!r}", [*T, f"{opt}={v}"]))
    for v in [
        "",
        "x",
        "1:2",
        "1:2:3",
        "a:1:1,0,0",
        "1:a:1,0,0",
        "1:1:a,0,0",
        "1:1:1,0",
        "1:1:1,0,0:0",
        "1:1:1,0,0:-1",
        "1:1:0,0,0",
        "-1:1:1,0,0",
        "1:-1:1,0,0",
        "nan:1:1,0,0",
        "1:inf:1,0,0",
        "1:1:nan,0,0",
        "1e300:1:1,0,0",
        "1:1e300:1,0,0",
        "1:1:1,0,0:1e300",
        "100:1:1,0,0",
        "15.4:1:1,0,0",
    ]:
        cases.append(Case("options", f"--push {v!r}", [*T, f"--push={v}"]))
    for opt in (
        "--plant",
        "--scene",
        "--robot",
        "--adapt",
        "--fapa-solver",
        "--mpc-solver",
        "--sensing",
    ):
        for v in ["", " ", "bogus", "../x", "a" * 300]:
            cases.append(Case("options", f"{opt} {v[:10]!r}", [*T, f"{opt}={v}"]))
    contradictions = [
        ["--rrd", "x.rrd", "--no-rrd"],
        ["--push", "1:1:1,0,0", "--no-push"],
        ["--fapa-solver", "ipopt"],
        ["--sensing", "noisy"],
        ["--seed", "1"],
        ["--connect", "--serve"],
        ["--web-port", "8000"],
        ["--connect", "http://127.0.0.1:9876/proxy"],
        ["--connect", "rerun+http://127.0.0.1:1/proxy"],
        ["--serve", "127.0.0.1:99999"],
    ]
    cases += [Case("options", " ".join(c), [*T, *c]) for c in contradictions]
    return cases


def output_cases() -> list[Case]:
    def mkdir(name: str) -> Callable[[Path], None]:
        return lambda d: (d / name).mkdir()

    scene = (scenes_dir() / "empty.toml").read_text()
    out = [
        ("summary is a folder", ["--summary", "f"], mkdir("f")),
        ("rrd is a folder", ["--rrd", "f"], mkdir("f")),
        ("summary under a file", ["--summary", "x/s.json"], text_file("x", "1")),
        ("summary in /proc", ["--summary", "/proc/fapa/s.json"], None),
        ("summary in /sys", ["--summary", "/sys/fapa.json"], None),
        ("summary long name", ["--summary", "a" * 300], None),
        ("summary deep path", ["--summary", "a/" * 3000 + "x"], None),
        ("summary empty", ["--summary", ""], None),
        ("rrd = summary", ["--rrd", "o.x", "--summary", "o.x"], None),
        (
            "summary = scene",
            ["--scene", "s.toml", "--summary", "s.toml"],
            text_file("s.toml", scene),
        ),
        ("rrd = scene", ["--scene", "./s.toml", "--rrd", "s.toml"], text_file("s.toml", scene)),
        (
            "summary = scene via ..",
            ["--scene", "s.toml", "--summary", "f/../s.toml"],
            lambda d: (text_file("s.toml", scene)(d), (d / "f").mkdir()),
        ),
    ]
    cases = []
    for name, args, setup in out:
        base = [a for a in T if a != "--no-rrd"] if "--rrd" in args else T
        cases.append(Case("outputs", name, [*base, *args], setup))
    return cases


def scene_cases() -> list[Case]:
    base = (scenes_dir() / "empty.toml").read_text()
    cases = []
    run = [*T[:4], "s.toml", *T[5:], "--duration", "1"]
    for key in (
        "x",
        "y",
        "lx",
        "ly",
        "z",
        "yaw",
        "step_length",
        "step_width",
        "t_ds",
        "t_ss",
        "t_init",
        "final_stand",
        "max_footsteps",
    ):
        for v in [*BAD_TOML_VALUES, None]:
            text = replace_line(base, key, v)
            if text == base:
                continue
            if v is None and key in ("yaw", "t_init", "final_stand", "max_footsteps"):
                continue  # optional: removing it is valid
            cases.append(
                Case("scene", f"{key} = {v}", run, text_file("s.toml", text), expectation(key, v))
            )
    for v in [
        "5",
        '"x"',
        "[]",
        "[[0, 0]]",
        "[[0, 0], [0, 0]]",
        "[[0, 0], [nan, 0]]",
        "[[0, 0], [1e300, 0]]",
        "[[0, 0], [1, 2, 3]]",
        '[[0, 0], ["a", 0]]',
        "[[0.0, 0.0], [300.0, 0.0]]",
    ]:
        cases.append(
            Case(
                "scene",
                f"waypoints = {v}",
                run,
                text_file("s.toml", replace_line(base, "waypoints", v)),
            )
        )
    for v in ["5", '"x"', "[]", "[1, 2, 3]", "[{x = 0}, {x = 1}, {x = 2}]"]:
        plan = base.split("[plan]")[0] + f"[plan]\nfootsteps = {v}\n"
        cases.append(Case("scene", f"footsteps = {v}", run, text_file("s.toml", plan)))
    for name, data in [
        ("not UTF-8", b"\xff\xfe" + base.encode()),
        ("latin-1 comment", base.encode() + "# caf\u00e9\n".encode("latin-1")),
        ("truncated", base.encode()[: len(base) // 2]),
        ("empty", b""),
        ("binary", bytes(range(256))),
        ("deep nesting", b"x = " + b"[" * 5000 + b"]" * 5000),
        (
            "10k blocks",
            (base.split("[plan]")[0] * 1).encode()
            + b"[[blocks]]\nx=0\ny=0\nlx=1\nly=1\nz=0\n" * 10000
            + b"[plan]"
            + base.split("[plan]")[1].encode(),
        ),
        ("unknown top field", base.encode() + b"\nfoo = 1\n"),
        ("description not a string", b"description = 5\n" + base.split("\n", 1)[1].encode()),
    ]:
        cases.append(Case("scene", name, run, text_file("s.toml", data)))
    cases.append(
        Case(
            "scene",
            "scene is a folder",
            [*T[:4], "d.toml", *T[5:]],
            lambda d: (d / "d.toml").mkdir(),
        )
    )
    cases.append(Case("scene", "missing file", [*T[:4], "nope.toml", *T[5:]]))
    return cases


def robot_cases() -> list[Case]:
    base = (robots_dir() / "template" / "robot.toml").read_text()
    cases = []
    for key in (
        "mass",
        "length",
        "width",
        "com_height",
        "swing_height",
        "dz_min",
        "dz_max",
        "dtheta_min",
        "t_ds_min",
        "t_ss_max",
    ):
        for v in BAD_TOML_VALUES:
            cases.append(
                robot_case(f"{key} = {v}", replace_line(base, key, v), expectation(key, v))
            )
    for v in [
        '"abc"',
        "[]",
        "[[0, 0], [1, 0]]",
        "[[0, 0], [0, 0], [0, 0]]",
        "[[0, 0], [1, 1], [2, 2]]",
        "[[0.28, 0.13], [-0.2, 0.13], [-0.12, 0.43], [0.2, 0.43]]",
        "[[0, nan], [1, 0], [1, 1]]",
        "[[0, 0], [1e300, 0], [0, 1]]",
        "[[0, 0], [1, 0], [0, 1, 2]]",
    ]:
        cases.append(
            robot_case(f"kinematic_region = {v}", replace_line(base, "kinematic_region", v))
        )
    for name, text in [
        ("no [foot]", base.replace("[foot]", "[feet]")),
        ("unknown field", base + "\nwheels = 4\n"),
        ("bounds min > max", replace_line(base, "dz_min", "0.5")),
        ("bounds unknown", replace_line(base, "t_xx_max", "1.0")),
    ]:
        cases.append(robot_case(name, text))
    cases.append(robot_case("not UTF-8", b"\xff" + base.encode()))
    return cases


def robot_case(name: str, text: str | bytes, expect: str = "refuse") -> Case:
    def setup(d: Path) -> None:
        for r in ("template", "bad"):
            (d / "robots" / r).mkdir(parents=True)
        (d / "robots" / "template" / "robot.toml").write_text(
            (robots_dir() / "template" / "robot.toml").read_text()
        )
        data = text.encode() if isinstance(text, str) else text
        (d / "robots" / "bad" / "robot.toml").write_bytes(data)

    return Case(
        "robot", name, [*T, "--robot", "bad", "--duration", "1"], setup, expect, robots=True
    )


GOOD_SPEC = (Path(__file__).parent / "sweeps" / "smoke.toml").read_text()
"""The smallest valid sweep spec (2 runs), which the spec cases vary."""


def spec_cases() -> list[Case]:
    sweep = ["sweep", "spec.toml", "--out", "o", "--workers", "1", "--no-progress"]
    cases = []
    for key in (
        "directions",
        "times",
        "magnitudes",
        "push_duration",
        "jitter",
        "time_limit",
        "settle",
        "seeds",
        "phase_step",
        "max_runs",
        "rrd",
        "scenes",
        "plants",
        "adapt",
    ):
        for v in [*BAD_TOML_VALUES, "1000000", '["empty", "empty"]']:
            text = replace_line(GOOD_SPEC, key, v)
            expect = "any" if key == "settle" and v == "false" else expectation(key, v)
            cases.append(Case("spec", f"{key} = {v}", sweep, text_file("spec.toml", text), expect))
    for v in [
        "{ lo = 0.0, hi = 1.0, tol = 1e-300 }",
        "{ lo = 0.0, hi = 1e300, tol = 1.0 }",
        "{ lo = 1.0, hi = 0.5, tol = 0.1 }",
        "{ lo = 0.0, hi = 1.0 }",
        "{ lo = 0.0, hi = 1.0, tol = 0 }",
    ]:
        text = replace_line(GOOD_SPEC, "magnitudes", None) + f"bisection = {v}\n"
        cases.append(Case("spec", f"bisection = {v}", sweep, text_file("spec.toml", text)))
    big = replace_line(GOOD_SPEC, "directions", "360")
    big = replace_line(big, "magnitudes", "[" + ", ".join(str(m) for m in range(100)) + "]")
    cases.append(Case("spec", "36 000 runs", sweep, text_file("spec.toml", big)))
    cases.append(
        Case("spec", "not UTF-8", sweep, text_file("spec.toml", b"\xff" + GOOD_SPEC.encode()))
    )
    for opt in (
        ["--workers", "0"],
        ["--workers", "100000"],
        ["--workers", "-1"],
        ["--scheduler", "http://127.0.0.1:1"],
        ["--scheduler", "tcp://127.0.0.1:1"],
        ["--scheduler", "tcp://127.0.0.1:99999"],
        ["--scheduler-timeout", "1e9"],
        ["--scheduler-timeout", "nan"],
    ):
        cases.append(Case("spec", " ".join(opt), [*sweep, *opt], text_file("spec.toml", GOOD_SPEC)))
    cases.append(
        Case(
            "spec",
            "scheduler not Dask",
            [*sweep, "--scheduler", "GARBAGE", "--scheduler-timeout", "3"],
            text_file("spec.toml", GOOD_SPEC),
        )
    )
    cases.append(
        Case(
            "spec",
            "out is a file",
            sweep,
            lambda d: (text_file("spec.toml", GOOD_SPEC)(d), (d / "o").write_text("x")),
        )
    )
    cases.append(Case("spec", "plot an empty folder", ["plot", "o"], lambda d: (d / "o").mkdir()))
    cases.append(
        Case(
            "spec",
            "plot a bad sweep.json",
            ["plot", "o"],
            lambda d: (
                (d / "o" / "runs").mkdir(parents=True),
                (d / "o" / "sweep.json").write_bytes(b"\xff"),
            ),
        )
    )
    return cases


def fault_cases() -> list[Case]:
    def signal_during(sig: int) -> Callable[[subprocess.Popen[str], Path], None]:
        def during(proc: subprocess.Popen[str], d: Path) -> None:
            deadline = time.monotonic() + 60
            while not list(d.glob(".r.rrd.*.part")) and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.3)
            proc.send_signal(sig)

        return during

    def old_recording_kept(d: Path, r: subprocess.CompletedProcess[str]) -> str | None:
        if r.returncode != 130:
            return "wrong exit"
        names = sorted(p.name for p in d.iterdir())
        if names != ["r.rrd"] or (d / "r.rrd").read_bytes() != b"old":
            return "written"
        return None

    run = [a for a in T if a != "--no-rrd"]
    cases = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        cases.append(
            Case(
                "faults",
                f"{signal.Signals(sig).name} mid-run",
                [*run, "--duration", "60", "--rrd", "r.rrd"],
                text_file("r.rrd", b"old"),
                expect="fault",
                during=signal_during(sig),
                check=old_recording_kept,
            )
        )
    return cases


# ----------------------------------------------------------------------------- judging


def judge(
    case: Case, d: Path, before: dict[str, str], r: subprocess.CompletedProcess[str] | None
) -> str:
    """The verdict: "ok", or the first violation."""
    if r is None:
        return "hang"
    if "Traceback" in r.stderr:
        return "traceback"
    if case.check is not None:
        return case.check(d, r) or "ok"
    if r.returncode == 0 and case.expect == "any":
        return "ok"
    if r.returncode == 0:
        return "accepted"
    lines = r.stderr.strip().splitlines()
    if r.returncode != 2 or not lines or not lines[-1].startswith("fapa: error: "):
        return "wrong exit"
    if snapshot(d) != before:
        return "written"
    return "ok"


def garbage_server() -> socket.socket:
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(16)

    def serve() -> None:
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            try:
                conn.sendall(b"\xff" * 64)
                conn.recv(1024)
            except OSError:
                pass
            finally:
                conn.close()

    threading.Thread(target=serve, daemon=True).start()
    return srv


def run_case(case: Case, garbage: str) -> tuple[Case, str, float, str]:
    with tempfile.TemporaryDirectory(prefix="fapa-fuzz-") as tmp:
        d = Path(tmp)
        if case.setup is not None:
            case.setup(d)
        before = snapshot(d)
        args = [garbage if a == "GARBAGE" else a for a in case.args]
        cmd = [sys.executable, "-m", "fapa.cli", *args]
        if case.robots:
            cmd = [sys.executable, "-c", HARNESS, str(d / "robots"), *args]
        t0 = time.monotonic()
        proc = subprocess.Popen(
            cmd, cwd=d, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        if case.during is not None:
            case.during(proc, d)
        try:
            out, err = proc.communicate(timeout=case.timeout)
            r: subprocess.CompletedProcess[str] | None = subprocess.CompletedProcess(
                cmd, proc.returncode, out, err
            )
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            r = None
        wall = time.monotonic() - t0
        verdict = judge(case, d, before, r)
        detail = "" if r is None else (r.stderr.strip().splitlines() or [""])[-1][:160]
        shutil.rmtree(d / "robots", ignore_errors=True)
        return case, verdict, wall, detail


GROUPS = {
    "options": run_option_cases,
    "outputs": output_cases,
    "scene": scene_cases,
    "robot": robot_cases,
    "spec": spec_cases,
    "faults": fault_cases,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--jobs", type=int, default=2, help="cases run at a time (default 2)")
    parser.add_argument("--only", choices=sorted(GROUPS), action="append", help="only these groups")
    parser.add_argument("--show-failures", action="store_true", help="print every violation")
    args = parser.parse_args()
    cases = [c for g, make in GROUPS.items() if not args.only or g in args.only for c in make()]
    srv = garbage_server()
    garbage = f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    t0 = time.monotonic()
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(lambda c: run_case(c, garbage), cases))
    srv.close()
    verdicts = Counter(v for _, v, _, _ in results)
    print(f"{len(results)} cases in {time.monotonic() - t0:.0f} s (wall; {args.jobs} at a time)")
    for g in GROUPS:
        rs = [r for r in results if r[0].group == g]
        if rs:
            bad = sum(1 for r in rs if r[1] != "ok")
            print(
                f"  {g:<8} {len(rs):4d} cases, {bad} violations, slowest {max(r[2] for r in rs):.1f} s"
            )
    for v in ("traceback", "hang", "wrong exit", "written", "accepted"):
        print(f"  {v:<10} {verdicts.get(v, 0)}")
    print(f"  kept the contract: {verdicts.get('ok', 0)}/{len(results)}")
    if args.show_failures:
        for case, v, wall, detail in results:
            if v != "ok":
                print(f"{v}: [{case.group}] {case.name} ({wall:.1f} s): {detail}")


if __name__ == "__main__":
    main()
