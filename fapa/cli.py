"""The ``fapa`` command.

Exit codes: 0 when a run ran (whatever its outcome), 2 for bad input, 1 for an
internal error.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from fapa.errors import FapaError, InputError
from fapa.sim.push import PUSH_FORMAT, parse_push

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT = 0, 1, 2

DEFAULT_SCENE = "stairs"
DEFAULT_PLANT = "talos"
DEFAULT_ADAPT = "v-fapa"
DEFAULT_PUSHES = ("4.5:12:-2,-1,0", "8.5:10:1,-1,0")
"""The default run: ``fapa run`` with no option. Scene, plant and adaptation
default to it; its pushes apply only to ``fapa run`` with none of the options
that choose a run (``--scene``, ``--plant``, ``--robot``, ``--adapt``,
``--duration``): a run that is asked for gets the pushes it names."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        print(f"fapa: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_INPUT)


def _push(spec: str) -> object:
    try:
        return parse_push(spec)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``fapa`` command."""
    parser = _Parser(
        prog="fapa",
        description="Feasibility-Aware Plan Adaptation: IS-MPC + FAPA humanoid gait generation.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    r = sub.add_parser("run", help="run one closed-loop simulation")
    r.add_argument(
        "--scene", default=None, help=f"shipped scene or path to a .toml (default {DEFAULT_SCENE})"
    )
    r.add_argument(
        "--plant", default=None, help=f"template or a full-body robot (default {DEFAULT_PLANT})"
    )
    r.add_argument("--robot", default=None, help="gait parameters to use (default: the plant's)")
    r.add_argument(
        "--adapt", default=None, help=f"none | f-fapa | v-fapa (default {DEFAULT_ADAPT})"
    )
    r.add_argument(
        "--fapa-solver", default="default", help="FAPA solver (default, ipopt, bonmin, ...)"
    )
    r.add_argument(
        "--fapa-budget-ms",
        type=float,
        default=None,
        metavar="MS",
        help="wall-time budget of one FAPA run in ms, inf for none "
        "(default: fapa.adaptation.DEFAULT_BUDGET_MS, fitted to the 10 Hz period)",
    )
    r.add_argument(
        "--mpc-solver", default="structured", help="IS-MPC QP backend: structured | proxsuite"
    )
    r.add_argument(
        "--push",
        action="append",
        type=_push,
        default=None,
        metavar="SPEC",
        help=f"a push, repeatable: {PUSH_FORMAT}; the bare default run has "
        f"{' '.join(DEFAULT_PUSHES)}",
    )
    r.add_argument(
        "--no-push", action="store_true", help="no pushes (also none of the default run's)"
    )
    r.add_argument("--duration", type=float, default=None, help="stop after S seconds of sim time")
    r.add_argument(
        "--sensing",
        default="noisy",
        help="full-body sensors: noisy (default) | ideal (the same sensors without noise)",
    )
    r.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    r.add_argument(
        "--no-replan",
        action="store_true",
        help="on a scene planned to a goal, do not replan when FAPA fails or the plan strays",
    )
    r.add_argument(
        "--stop-on-infeasible",
        action="store_true",
        help="end a full-body run at the first infeasible IS-MPC QP (as the template does)",
    )
    r.add_argument("--rrd", type=Path, default=None, help="write a rerun recording here")
    r.add_argument("--no-rrd", action="store_true", help="do not write a recording")
    r.add_argument("--summary", type=Path, default=None, help="write the summary JSON here")

    sw = sub.add_parser("sweep", help="run a push-recovery sweep (a TOML spec) into a folder")
    sw.add_argument("spec", type=Path, help="sweep spec (.toml), see experiments/sweeps/")
    sw.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    where = sw.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: the cores)"
    )
    where.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="run on this Dask scheduler's cluster"
    )
    sw.add_argument("--plot", action="store_true", help="also write the plots (as fapa plot)")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")

    pl = sub.add_parser("plot", help="plot a sweep's results (PNG files in its folder)")
    pl.add_argument("dir", type=Path, metavar="DIR", help="output folder of fapa sweep")

    wo = sub.add_parser("world", help="write a generated world (a scene file for the planner)")
    wo.add_argument("kind", nargs="?", default=None, help="kind of world (see fapa worlds)")
    wo.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    wo.add_argument("--out", type=Path, default=None, metavar="FILE", help="scene file to write")
    wo.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a parameter of the kind, repeatable",
    )
    wo.add_argument("--list", action="store_true", help="list the kinds and their parameters")
    sub.add_parser("worlds", help="list the kinds of generated world and their parameters")

    sub.add_parser("scenes", help="list the shipped scenes")
    sub.add_parser("robots", help="list the shipped robots")
    return parser


def _summary_line(summary: dict[str, object]) -> str:
    mpc = summary["mpc"]
    assert isinstance(mpc, dict)
    ms = mpc["solve_ms"]
    line = (
        f"{summary['outcome']}: t={summary['t_end']:.2f} s, "
        f"steps {summary['steps_taken']}/{summary['steps_planned']}, "
        f"MPC {ms['median']:.3f}/{ms['max']:.3f} ms (median/max), "
        f"infeasible ticks {mpc['infeasible']}, RTF {summary['real_time_factor']}"
    )
    fapa = summary.get("fapa")
    if isinstance(fapa, dict) and fapa.get("solves"):
        fm = fapa["solve_ms"]
        line += (
            f", FAPA {fapa['solves']} solves / {fapa['adaptations']} adaptations / "
            f"{fapa['failures']} failures, {fm['mean']:.2f}/{fm['max']:.2f} ms (mean/max)"
        )
    if summary.get("reason"):
        line += f" — {summary['reason']}"
    return line


def _cmd_run(args: argparse.Namespace) -> int:
    from fapa.run import RunConfig, run

    default_run = all(
        v is None for v in (args.scene, args.plant, args.robot, args.adapt, args.duration)
    )
    pushes = tuple(args.push or ())
    if not pushes and default_run:
        pushes = tuple(parse_push(p) for p in DEFAULT_PUSHES)
    if args.no_push:
        pushes = ()
    rrd = args.rrd
    if rrd is None and not args.no_rrd:
        rrd = Path("fapa.rrd")
    if args.no_rrd:
        rrd = None
    config = RunConfig(
        scene=args.scene or DEFAULT_SCENE,
        plant=args.plant or DEFAULT_PLANT,
        robot=args.robot,
        adapt=args.adapt or DEFAULT_ADAPT,
        fapa_solver=args.fapa_solver,
        pushes=pushes,  # type: ignore[arg-type]
        duration=args.duration,
        rrd=rrd,
        summary=args.summary,
        mpc_solver=args.mpc_solver,
        sensing=args.sensing,  # checked by run.check_config
        seed=args.seed,
        stop_on_infeasible=True if args.stop_on_infeasible else None,
        replan=not args.no_replan,
    )
    if args.fapa_budget_ms is not None:
        config = replace(config, fapa_budget_ms=args.fapa_budget_ms)
    result = run(config)
    print(_summary_line(result.summary))
    if result.summary.get("rrd"):
        print(f"recording: {result.summary['rrd']}")
    return EXIT_INTERNAL if result.summary["outcome"] == "error" else EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    from fapa.sweep import load_spec, run_sweep

    spec = load_spec(args.spec)
    result = run_sweep(
        spec,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
    )
    print(result.summary_md)
    print(
        f"{result.new_runs} runs made, {result.reused_runs} already recorded, "
        f"{result.wall_time_s:.1f} s; results: {args.out / 'runs'}, "
        f"table: {args.out / 'summary.md'}"
    )
    if args.plot:
        from fapa.sweep.plots import plot_sweep

        for path in plot_sweep(args.out):
            print(f"plot: {path}")
    if result.lost_runs:
        print(
            f"fapa: {result.lost_runs} runs could not be executed; "
            "run the same command again to retry them",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    return EXIT_OK


def _cmd_plot(args: argparse.Namespace) -> int:
    from fapa.sweep.plots import plot_sweep

    for path in plot_sweep(args.dir):
        print(f"plot: {path}")
    return EXIT_OK


def _cmd_world(args: argparse.Namespace) -> int:
    from fapa.worlds import KINDS, generate, parse_param, write_scene

    if args.list:
        return _cmd_worlds()
    if args.kind is None or args.out is None:
        raise InputError(
            f"fapa world needs KIND and --out FILE (kinds: {', '.join(KINDS)}), or --list"
        )
    params = dict(parse_param(spec) for spec in args.param)
    world = generate(args.kind, args.seed, params)
    path = write_scene(world, args.out)
    gx, gy, _ = world.goal
    print(
        f"{path}: {args.kind} world, seed {args.seed}, {len(world.blocks)} blocks, "
        f"goal ({gx:.3f}, {gy:.3f})"
    )
    return EXIT_OK


def _cmd_worlds() -> int:
    from fapa.worlds import KINDS

    for name, k in KINDS.items():
        print(f"{name:<16}  {k.description}")
        for p, default in k.defaults.items():
            print(f"    {p}={default:g}  {k.docs[p]}")
    return EXIT_OK


def _cmd_scenes() -> int:
    from fapa.scene import available_scenes

    rows = available_scenes()
    width = max(len(n) for n, _ in rows)
    for name, desc in rows:
        print(f"{name:<{width}}  {desc}")
    return EXIT_OK


def _cmd_robots() -> int:
    from fapa.robot import available_robots, load_robot

    for name in available_robots():
        print(f"{name:<10}  {load_robot(name).description}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fapa`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "sweep":
            return _cmd_sweep(args)
        if args.command == "plot":
            return _cmd_plot(args)
        if args.command == "world":
            return _cmd_world(args)
        if args.command == "worlds":
            return _cmd_worlds()
        if args.command == "scenes":
            return _cmd_scenes()
        if args.command == "robots":
            return _cmd_robots()
        parser.print_help()
        return EXIT_INPUT
    except InputError as exc:
        print(f"fapa: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except FapaError as exc:
        print(f"fapa: internal error: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    except KeyboardInterrupt:
        print("fapa: interrupted", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
