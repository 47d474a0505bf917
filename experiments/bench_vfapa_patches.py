"""Benchmark: V-FAPA solve time and tolerated push against the patches per footstep.

Worlds with 1 to about 12 candidate patches per footstep (the footstep's patch
and those adjacent to it, as the enumeration counts them, over the footsteps
adapted after the push): a flat floor, the
shipped ``two-patches`` and ``stairs``, and stepping stones (0.4 × 0.3 m
stones in a brick bond at two or three heights, with a 0.2 m, 0.3 m wide walk
on the centres of the two middle rows). The scene files are written to
``experiments/vfapa/scenes/``. Template plant, closed loop, one push at 4.5 s
in direction (−2, −1, 0).

1. Solve time. Per world, the largest push magnitude the exhaustive
   enumeration survives (bisection), then runs with 0, 1/3, 2/3 and all of it;
   every FAPA call of those runs (robust and ε-margin searches together, as
   the run loop times them) for the enumeration (no budget), the branch and
   bound (the default budgets: 50 ms, and 10 ms for a search that holds a
   verified plan) and bonmin (no budget; worlds of at most
   ``--bonmin-patches`` patches per footstep). Also the smallest real-time
   factor of the runs.
2. Tolerated push. On the stones world of about 7 patches per footstep, the
   largest magnitude survived in 8 directions (bisection to ``--tol``), the
   enumeration, the branch and bound and the branch and bound without a
   budget side by side (bonmin only if asked with ``--push-methods``: on
   this world its runs take hours).
3. Against the targets: on the worlds of at least 6 patches per footstep,
   the branch and bound's mean, p95 and max call, its smallest real-time
   factor, and its tolerated push over the enumeration's.

Writes ``experiments/vfapa/bench.json``, ``bench.md`` (the tables) and
``patches.png``, and prints the tables. Timings depend on the machine's
load and speed: the load average and the time of a fixed pure-Python loop
(:func:`python_speed`; a machine shared with others can change speed with
no load of its own) are printed and recorded. The enumeration has no
budget, so what it survives does not depend on the machine:
``--reuse-exhaustive`` takes its tolerated pushes from ``bench.json``
instead of bisecting again (its call times are measured again anyway).

    python experiments/bench_vfapa_patches.py [--jobs 1] [--tol 0.5] [--only time|push|report]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from fapa.adaptation import DEFAULT_BUDGET_MS, AdaptationLoop
from fapa.robot import load_robot
from fapa.run import RunConfig, run
from fapa.scene import load_scene
from fapa.sim.push import make_push

OUT = Path(__file__).resolve().parent / "vfapa"
T_PUSH, SETTLE = 4.5, 4.0
DIRECTION = (-2.0, -1.0, 0.0)
STEP, WIDTH, LENGTH = 0.2, 0.3, 3.2
METHODS = {
    # label: (solver, budget [ms])
    "exhaustive": ("exhaustive", math.inf),
    "branch and bound": ("default", DEFAULT_BUDGET_MS),
    "bonmin": ("bonmin", math.inf),
    "branch and bound, no budget": ("default", math.inf),
}
TIME_METHODS = ("exhaustive", "branch and bound", "bonmin")
PUSH_WORLD = "stones-7"


# ------------------------------------------------------------------ worlds


def _stones(rows: int, heights: str, keep: float, seed: int = 0) -> list[dict[str, float]]:
    """Blocks of a stones world: ``rows`` rows of stones in a brick bond between two platforms.

    ``heights``: ``"three"`` (no two touching stones alike) or ``"rows"`` (one
    height per row). Stones outside the two middle rows are kept with
    probability ``keep``.
    """
    rng = np.random.default_rng(seed)
    blocks = [dict(x=-0.075, y=0.0, lx=0.85, ly=1.2, z=0.0)]
    for r in range(rows):
        y = round((r - (rows - 1) / 2) * WIDTH, 6)
        off = STEP if r % 2 == (rows // 2) % 2 else 0.0
        for c in range(int(LENGTH / (2 * STEP)) + 2):
            x = round(off + 2 * STEP * c, 6)  # rounded: no slivers between touching stones
            if not 0.35 <= x <= LENGTH - 0.3 or (abs(y) > 0.2 and rng.uniform() >= keep):
                continue
            level = (c - r) % 3 if heights == "three" else r % 2
            blocks.append(dict(x=x, y=y, lx=2 * STEP, ly=WIDTH, z=round(0.02 + 0.03 * level, 6)))
    blocks.append(dict(x=LENGTH + 0.075, y=0.0, lx=0.85, ly=1.2, z=0.0))
    return blocks


def _scene_text(description: str, blocks: list[dict[str, float]]) -> str:
    lines = [f'description = "{description}"', ""]
    for b in blocks:
        lines += ["[[blocks]]", *(f"{k} = {v}" for k, v in b.items()), ""]
    lines += [
        "[plan]",
        'generator = "walk"',
        f"waypoints = [[0.0, 0.0], [{LENGTH}, 0.0]]",
        f"step_length = {STEP}",
        f"step_width = {WIDTH}",
        "t_ds = 0.4",
        "t_ss = 0.6",
        'first = "left"',
        "t_init = 1.0",
        "final_stand = 1.0",
    ]
    return "\n".join(lines) + "\n"


def write_worlds() -> dict[str, str]:
    """Write the generated scenes; world name → scene (shipped name or path)."""
    out = OUT / "scenes"
    out.mkdir(parents=True, exist_ok=True)
    generated = {
        "flat": ("a flat floor", [dict(x=1.6, y=0.0, lx=4.4, ly=1.2, z=0.0)]),
        "stones-5": ("two rows of stones, three heights", _stones(2, "three", 0.0)),
        "stones-7": ("four rows of stones, three heights", _stones(4, "three", 1.0)),
        "stones-12": ("two rows of stones, one height per row", _stones(2, "rows", 0.0)),
    }
    scenes = {"two-patches": "two-patches", "stairs": "stairs"}
    for name, (desc, blocks) in generated.items():
        path = out / f"{name}.toml"
        path.write_text(_scene_text(desc, blocks))
        scenes[name] = str(path)
    return scenes


def patches_per_footstep(scene: str) -> float:
    """Mean of 1 + the patches adjacent to theirs over the footsteps FAPA adapts after the push.

    (Those starting between the push and the run's end.)
    """
    robot = load_robot("template")
    world, plan = load_scene(scene).build(robot)
    counts = []
    starts = plan.start_times
    for j, f in enumerate(plan.steps):
        if not T_PUSH <= starts[j] <= T_PUSH + SETTLE:
            continue
        p = world.patch_at((f.x, f.y), z=f.z, tol=1e-6)
        assert p is not None
        counts.append(1 + len(world.adjacent(p.index)))
    return float(np.mean(counts))


# ------------------------------------------------------------------ runs


@contextlib.contextmanager
def fapa_calls() -> Iterator[list[float]]:
    """The time [ms] of every FAPA call of the runs inside, as the run loop measures it."""
    calls: list[float] = []
    summary = AdaptationLoop.summary

    def keep(loop: AdaptationLoop) -> dict[str, Any]:
        calls.extend(loop.solve_ms)
        return summary(loop)

    AdaptationLoop.summary = keep  # type: ignore[method-assign]  # collects the calls, restored below
    try:
        yield calls
    finally:
        AdaptationLoop.summary = summary  # type: ignore[method-assign]  # the original


def one_run(scene: str, method: str, magnitude: float, direction=DIRECTION) -> dict[str, Any]:
    """One closed-loop run; its outcome, real-time factor and FAPA call times [ms]."""
    solver, budget = METHODS[method]
    pushes = (make_push(T_PUSH, magnitude, direction),) if magnitude > 0 else ()
    config = RunConfig(
        scene=scene,
        adapt="v-fapa",
        fapa_solver=solver,
        fapa_budget_ms=budget,
        pushes=pushes,
        duration=T_PUSH + SETTLE,
    )
    with threadpool_limits(limits=1, user_api="blas"), fapa_calls() as calls:
        s = run(config).summary
    nlp = s["fapa"]["nlp_solves"]
    return {"outcome": s["outcome"], "rtf": s["real_time_factor"], "calls": calls, "nlp": nlp}


def tolerated(scene: str, method: str, direction, hi: float, tol: float) -> float:
    """Largest magnitude in [0, hi] [m/s²] survived, by bisection to ``tol``."""
    if one_run(scene, method, hi, direction)["outcome"] == "completed":
        return hi
    lo = 0.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if one_run(scene, method, mid, direction)["outcome"] == "completed":
            lo = mid
        else:
            hi = mid
    return lo


def _timing(args: tuple[str, str, float]) -> dict[str, Any]:
    scene, method, m_ex = args
    calls: list[float] = []
    rtfs, outcomes, nlp = [], [], 0
    for frac in (0.0, 1 / 3, 2 / 3, 1.0):
        r = one_run(scene, method, frac * m_ex)
        calls += r["calls"]
        nlp += r["nlp"]
        rtfs.append(r["rtf"])
        outcomes.append(r["outcome"])
    a = np.asarray(calls) if calls else np.zeros(1)
    return {
        "mean": float(a.mean()),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
        "calls": len(calls),
        "rtf_min": min(rtfs),
        "rtfs": rtfs,
        "nlp_solves": nlp,
        "outcomes": outcomes,
    }


def time_phase(
    scenes: dict[str, str], jobs: int, tol: float, bonmin_patches: float, known: dict[str, float]
) -> dict:
    """``known``: the enumeration's tolerated push per world, when reused."""
    ppf = {w: patches_per_footstep(s) for w, s in scenes.items()}
    print("patches per footstep:", {w: round(v, 1) for w, v in ppf.items()}, flush=True)
    with ProcessPoolExecutor(jobs) as pool:
        m_ex = (
            {w: known[w] for w in scenes}
            if all(w in known for w in scenes)
            else dict(
                zip(
                    scenes,
                    pool.map(
                        tolerated,
                        scenes.values(),
                        ["exhaustive"] * len(scenes),
                        [DIRECTION] * len(scenes),
                        [40.0] * len(scenes),
                        [tol] * len(scenes),
                    ),
                    strict=True,
                )
            )
        )
        print("exhaustive tolerates:", m_ex, flush=True)
        jobs_list = [
            (w, m)
            for w in scenes
            for m in TIME_METHODS
            if m != "bonmin" or ppf[w] <= bonmin_patches
        ]
        results = pool.map(_timing, [(scenes[w], m, m_ex[w]) for w, m in jobs_list])
        table: dict[str, dict[str, Any]] = {w: {} for w in scenes}
        for (w, m), r in zip(jobs_list, results, strict=True):
            table[w][m] = r
            print(f"{w:12s} {m:17s} {r}", flush=True)
    return {"patches_per_footstep": ppf, "exhaustive_tolerates": m_ex, "times": table}


def _push(args: tuple[str, str, tuple[float, float, float], float]) -> float:
    scene, method, direction, tol = args
    return tolerated(scene, method, direction, 40.0, tol)


def push_phase(
    scenes: dict[str, str],
    jobs: int,
    tol: float,
    methods: list[str],
    few: dict[str, int],
    which: list[int],
    known: dict[str, dict[str, float]],
) -> dict:
    """Tolerated pushes in the directions 45 k° (k in ``which``); ``few``: methods run
    on their first directions only; ``known``: results reused (method → direction → value)."""
    directions = [
        (round(math.cos(k * math.pi / 4), 6), round(math.sin(k * math.pi / 4), 6), 0.0)
        for k in which
    ]
    todo = [
        (m, d)
        for m in methods
        for i, d in enumerate(directions)
        if i < few.get(m, len(directions)) and str(d) not in known.get(m, {})
    ]
    with ProcessPoolExecutor(jobs) as pool:
        got = pool.map(_push, [(scenes[PUSH_WORLD], m, d, tol) for m, d in todo])
        out: dict[str, dict[str, float]] = {m: dict(known.get(m, {})) for m in methods}
        for (m, d), v in zip(todo, got, strict=True):
            out[m][str(d)] = v
            print(f"{PUSH_WORLD} {m:17s} {d}: {v:.2f} m/s²", flush=True)
    every = [
        (round(math.cos(k * math.pi / 4), 6), round(math.sin(k * math.pi / 4), 6), 0.0)
        for k in range(8)
    ]
    return {"world": PUSH_WORLD, "directions": [str(d) for d in every], "tolerated": out}


# ------------------------------------------------------------------ report


def python_speed() -> float:
    """Wall time [s] of a fixed pure-Python loop (5·10⁶ iterations): the machine's speed now."""
    t0, acc = time.perf_counter(), 0
    for i in range(5_000_000):
        acc += i * i % 7
    return time.perf_counter() - t0


def _machine(m: dict[str, Any]) -> str:
    speed = (
        f" A fixed pure-Python loop took {m['speed_start_s']:.2f} → {m['speed_end_s']:.2f} s."
        if "speed_start_s" in m
        else ""
    )
    reused = (
        " The enumeration's tolerated pushes were reused from the previous bench.json "
        "(`--reuse-exhaustive`; it has no budget, so they do not depend on the load)."
        if m.get("reused_exhaustive")
        else ""
    )
    return (
        f"Load average {m['load_start']:.2f} → {m['load_end']:.2f} on {m['cpus']} CPUs, "
        f"{m['jobs']} run(s) at a time, {m['wall_s']:.0f} s.{speed}{reused}"
    )


def tables(data: dict) -> str:
    lines = []
    if "time" in data:
        t = data["time"]
        lines += [_machine(t["machine"]), ""]
        lines += [
            "| world | patches per footstep | exhaustive tolerates [m/s²] | method | calls "
            "| NLP solves | mean [ms] | p95 [ms] | max [ms] | min RTF "
            "| outcomes (0, 1/3, 2/3, 1) |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for w, per in sorted(t["times"].items(), key=lambda kv: t["patches_per_footstep"][kv[0]]):
            for m, r in per.items():
                lines.append(
                    f"| {w} | {t['patches_per_footstep'][w]:.1f} | {t['exhaustive_tolerates'][w]:.1f} "
                    f"| {m} | {r['calls']} | {r.get('nlp_solves', '—')} "
                    f"| {r['mean']:.2f} | {r['p95']:.2f} | {r['max']:.2f} "
                    f"| {r['rtf_min']:.1f} | {', '.join(r['outcomes'])} |"
                )
        lines += ["", LEGEND, ""]
    if "push" in data:
        p = data["push"]
        methods = [m for m in p["tolerated"] if p["tolerated"][m]]
        lines += [_machine(p["machine"]), ""]
        lines += [
            f"Tolerated push on `{p['world']}` [m/s²] (push at {T_PUSH} s, 0.01 s):",
            "",
            "| direction | " + " | ".join(methods) + " |",
            "| --- |" + " --- |" * len(methods),
        ]
        for d in p["directions"]:
            cells = [
                f"{p['tolerated'][m][d]:.2f}" if d in p["tolerated"][m] else "—" for m in methods
            ]
            lines.append(f"| {d} | " + " | ".join(cells) + " |")
        tol = p["tolerated"]
        means = [np.mean(list(tol[m].values())) for m in methods]
        lines.append("| mean (its directions) | " + " | ".join(f"{v:.2f}" for v in means) + " |")
        if "exhaustive" in tol:
            ratios = [
                sum(tol[m].values()) / sum(tol["exhaustive"][d] for d in tol[m])
                if all(d in tol["exhaustive"] for d in tol[m])
                else math.nan
                for m in methods
            ]
            lines.append(
                "| ÷ exhaustive (same directions) | "
                + " | ".join(f"{v:.3f}" for v in ratios)
                + " |"
            )
        lines.append("")
    return "\n".join(lines + targets(data))


LEGEND = (
    "Per world and method, four closed-loop runs (template plant, 8.5 s, one push at "
    f"{T_PUSH} s in direction {DIRECTION} of 0, 1/3, 2/3 and all of the largest magnitude "
    "the enumeration survives): calls and NLP solves are those of the four runs (the NLP "
    "solves do not depend on the machine's load when the method has no budget); mean, p95 "
    "and max over every FAPA call (its searches together, wall time); min RTF the smallest "
    "of the four runs' real-time factors (simulated time over the wall time of the whole "
    "run loop: IS-MPC, FAPA and plant)."
)

MANY = 6.0
"""Patches per footstep from which the targets apply."""


def targets(data: dict) -> list[str]:
    """The branch and bound against the targets, on the worlds of at least :data:`MANY` patches."""
    lines = []
    if "time" in data:
        t = data["time"]
        lines += [
            f"Branch and bound on the worlds of at least {MANY:g} patches per footstep "
            "(targets: mean ≤ 5 ms, p95 ≤ 15 ms, max ≤ 25 ms, RTF ≥ 15):",
            "",
            "| world | mean [ms] | p95 [ms] | max [ms] | min RTF | met |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for w, per in t["times"].items():
            r = per.get("branch and bound")
            if r is None or t["patches_per_footstep"][w] < MANY:
                continue
            met = [r["mean"] <= 5, r["p95"] <= 15, r["max"] <= 25, r["rtf_min"] >= 15]
            names = ("mean", "p95", "max", "RTF")
            verdict = (
                "all"
                if all(met)
                else "not " + ", ".join(n for n, m in zip(names, met, strict=True) if not m)
            )
            lines.append(
                f"| {w} | {r['mean']:.2f} | {r['p95']:.2f} | {r['max']:.2f} | {r['rtf_min']:.1f} "
                f"| {verdict} |"
            )
        lines.append("")
    tol = data.get("push", {}).get("tolerated", {})
    if "exhaustive" in tol and "branch and bound" in tol:
        ex, bb = tol["exhaustive"], tol["branch and bound"]
        ds = [d for d in bb if d in ex]
        within = sum(bb[d] >= 0.95 * ex[d] for d in ds)
        lines += [
            f"Tolerated push: the branch and bound within 5 % of the enumeration in {within} "
            f"of {len(ds)} directions (target: all), "
            f"{sum(bb[d] for d in ds) / max(sum(ex[d] for d in ds), 1e-9):.3f} of it in total.",
            "",
        ]
    return lines


def plot(data: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    if "time" in data:
        t, ax = data["time"], axes[0]
        worlds = sorted(t["times"], key=lambda w: t["patches_per_footstep"][w])
        for m, color in zip(TIME_METHODS, ("tab:red", "tab:blue", "tab:green"), strict=True):
            ws = [w for w in worlds if m in t["times"][w]]
            x = [t["patches_per_footstep"][w] for w in ws]
            for stat, style in (("mean", "o-"), ("p95", "s--"), ("max", "^:")):
                ax.plot(
                    x, [t["times"][w][m][stat] for w in ws], style, color=color, label=f"{m} {stat}"
                )
        ax.set_yscale("log")
        ax.set_xlabel("candidate patches per footstep")
        ax.set_ylabel("FAPA call [ms]")
        ax.set_title("V-FAPA solve time (pushes up to the enumeration's limit)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=3)
    if "push" in data:
        p, ax = data["push"], axes[1]
        dirs = p["directions"]
        methods = [m for m in p["tolerated"] if p["tolerated"][m]]
        w = 0.8 / len(methods)
        for i, m in enumerate(methods):
            vals = [p["tolerated"][m].get(d, np.nan) for d in dirs]
            ax.bar(np.arange(len(dirs)) + i * w, vals, w, label=m)
        ax.set_xticks(np.arange(len(dirs)) + 0.4 - w / 2)
        ax.set_xticklabels([f"{45 * k}°" for k in range(len(dirs))])
        ax.set_xlabel("push direction (from +x)")
        ax.set_ylabel("tolerated push [m/s²]")
        ax.set_title(f"tolerated push on {p['world']}")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=1, help="runs in parallel (timings prefer 1)")
    ap.add_argument("--tol", type=float, default=0.5, help="bisection tolerance [m/s²]")
    ap.add_argument(
        "--only", choices=("time", "push", "report"), default=None, help="report: from bench.json"
    )
    ap.add_argument("--bonmin-patches", type=float, default=3.5, help="bonmin up to this many")
    ap.add_argument("--bonmin-directions", type=int, default=2, help="bonmin's push directions")
    ap.add_argument(
        "--push-methods",
        nargs="+",
        choices=list(METHODS),
        default=["exhaustive", "branch and bound", "branch and bound, no budget"],
        help="methods of the tolerated-push phase",
    )
    ap.add_argument(
        "--directions",
        nargs="+",
        type=int,
        default=list(range(8)),
        help="push directions of the tolerated-push phase, k for 45 k degrees",
    )
    ap.add_argument(
        "--reuse-exhaustive",
        action="store_true",
        help="the enumeration's tolerated pushes from bench.json (they do not depend on the load)",
    )
    args = ap.parse_args()
    t0 = time.perf_counter()
    load0, speed0 = os.getloadavg()[0], python_speed()
    print(
        f"load average at start {load0:.2f} ({os.cpu_count()} CPUs), speed {speed0:.2f} s",
        flush=True,
    )
    scenes = write_worlds()
    path = OUT / "bench.json"  # the other phase's results, if any, are kept
    data: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {}
    limits, pushes = {}, {}
    if args.reuse_exhaustive:
        limits = data.get("time", {}).get("exhaustive_tolerates", {})
        ex = data.get("push", {}).get("tolerated", {}).get("exhaustive", {})
        pushes = {"exhaustive": ex} if ex else {}
        print("reused from bench.json: the enumeration's tolerated pushes", limits, ex)
    new: dict[str, Any] = {}
    if args.only in (None, "time"):
        new["time"] = time_phase(scenes, args.jobs, args.tol, args.bonmin_patches, limits)
    if args.only in (None, "push"):
        few = {"bonmin": args.bonmin_directions}
        new["push"] = push_phase(
            scenes, args.jobs, args.tol, args.push_methods, few, args.directions, pushes
        )
    load1, speed1 = os.getloadavg()[0], python_speed()
    for phase in new:
        new[phase]["machine"] = {
            "cpus": os.cpu_count(),
            "load_start": load0,
            "load_end": load1,
            "speed_start_s": round(speed0, 3),
            "speed_end_s": round(speed1, 3),
            "wall_s": round(time.perf_counter() - t0, 1),
            "jobs": args.jobs,
            "reused_exhaustive": args.reuse_exhaustive,
        }
    if "push" in new and "push" in data:  # the methods run before stay
        new["push"]["tolerated"] = {**data["push"]["tolerated"], **new["push"]["tolerated"]}
    data.update(new)
    path.write_text(json.dumps(data, indent=2) + "\n")
    text = tables(data)
    (OUT / "bench.md").write_text(
        "# V-FAPA against the patches per footstep (generated)\n\n"
        + text
        + "\nRegenerate: `python experiments/bench_vfapa_patches.py`\n"
    )
    plot(data, OUT / "patches.png")
    print(text)
    print(
        f"load average at end {load1:.2f}, speed {speed1:.2f} s; total {time.perf_counter() - t0:.0f} s"
    )


if __name__ == "__main__":
    main()
