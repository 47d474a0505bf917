"""The ``fapa`` command.

Exit codes: 0 when a run ran (whatever its outcome, ``error`` included: the
summary holds the reason and stderr has a one-line note), 2 for bad input
(one line naming the option or field, nothing written), 1 for an internal
error or an output that could not be written, 130 when interrupted (SIGINT or
SIGTERM: the temporaries are removed, the outputs are left as they were).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fapa import atomic
from fapa.errors import FapaError, InputError
from fapa.sim.push import PUSH_FORMAT, Push, parse_push

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
MAX_WORKERS = 256
"""Most local worker processes of a sweep."""
DEFAULT_CONNECT = "rerun+http://127.0.0.1:9876/proxy"
DEFAULT_SERVE = "0.0.0.0:9876"

DEFAULT_SCENE = "stairs"
DEFAULT_PLANT = "talos"
DEFAULT_ADAPT = "v-fapa"
DEFAULT_PUSHES = ("4.5:12:-2,-1,0", "8.5:10:1,-1,0")
"""The default run: ``fapa run`` with no option. Scene, plant and adaptation
default to it; its pushes apply only to ``fapa run`` with none of the options
that choose a run (``--scene``, ``--plant``, ``--robot``, ``--adapt``,
``--duration``): a run that is asked for gets the pushes it names."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]  # NoReturn in typeshed: it exits 2
        self.print_usage(sys.stderr)
        if message.endswith("expected one argument"):
            message += " (write a value that starts with '-' as OPTION=VALUE)"
        print(f"fapa: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_INPUT)


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from exc
    if not 1 <= n <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"must be in 1..{MAX_WORKERS}, got {n}")
    return n


def _seconds(text: str) -> float:
    import math

    try:
        v = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from exc
    if not (math.isfinite(v) and 0.0 < v <= 3600.0):
        raise argparse.ArgumentTypeError(f"must be in (0, 3600] s, got {text}")
    return v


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

    _add_run(sub)
    _add_others(sub)
    return parser


def _add_run(sub: Any) -> None:
    """The ``fapa run`` options."""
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
    r.add_argument("--fapa-solver", default=None, help="FAPA solver (default, ipopt, bonmin, ...)")
    r.add_argument(
        "--fapa-budget-ms",
        type=float,
        default=None,
        metavar="MS",
        help="wall-time budget of one FAPA run in ms, inf for none "
        "(default: fapa.adaptation.DEFAULT_BUDGET_MS, fitted to the 10 Hz period)",
    )
    r.add_argument(
        "--mpc-solver", default="structured", help="IS-MPC QP solver: structured | proxsuite"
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
    r.add_argument(
        "--duration", type=float, default=None, help="stop after S seconds of sim time (<= 3600)"
    )
    r.add_argument(
        "--sensing",
        default=None,
        help="full-body sensors: ideal (the sensors without noise) | noisy (default: as in "
        "fapa.run.RunConfig)",
    )
    r.add_argument("--seed", type=int, default=None, help="seed of the noisy sensors (default 0)")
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
    _add_run_outputs(r)


def _add_run_outputs(r: Any) -> None:
    """The outputs of ``fapa run``: recording, summary, live view."""
    out = r.add_mutually_exclusive_group()
    out.add_argument("--rrd", type=Path, default=None, help="write a rerun recording here")
    out.add_argument("--no-rrd", action="store_true", help="do not write a recording")
    r.add_argument("--summary", type=Path, default=None, help="write the summary JSON here")
    live = r.add_mutually_exclusive_group()
    live.add_argument(
        "--connect",
        nargs="?",
        const=DEFAULT_CONNECT,
        default=None,
        metavar="URL",
        help=f"stream the run live to a running rerun viewer (default {DEFAULT_CONNECT})",
    )
    live.add_argument(
        "--serve",
        nargs="?",
        const=DEFAULT_SERVE,
        default=None,
        metavar="HOST:PORT",
        help=f"serve the run to viewers: a rerun gRPC server (default {DEFAULT_SERVE}) and a "
        "web viewer (--web-port), kept until Ctrl-C",
    )
    r.add_argument(
        "--web-port", type=int, default=9090, help="port of the --serve web viewer (default 9090)"
    )


def _add_others(sub: Any) -> None:
    """``fapa sweep``, ``plot``, ``world``, ``worlds``, ``scenes`` and ``robots``."""
    sw = sub.add_parser("sweep", help="run a push-recovery sweep (a TOML spec) into a folder")
    sw.add_argument("spec", type=Path, help="sweep spec (.toml), see experiments/sweeps/")
    sw.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    where = sw.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        help=f"local worker processes, 1..{MAX_WORKERS} (default: the cores)",
    )
    where.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on this Dask scheduler's cluster (tcp://HOST:PORT)",
    )
    sw.add_argument(
        "--scheduler-timeout",
        type=_seconds,
        default=30.0,
        metavar="S",
        help="time allowed to reach the scheduler and find a worker (default 30 s)",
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


def _choice(value: str | None, default: str, option: str) -> str:
    """An option's value, its default when not given; an empty value is refused."""
    if value is None:
        return default
    if not value.strip():
        raise InputError(f"{option}: empty value; leave the option out for {default!r}")
    return value


def _run_config(args: argparse.Namespace) -> Any:
    """The run the options ask for (checked for what the options alone can tell)."""
    from fapa.run import RunConfig

    default_run = all(
        v is None for v in (args.scene, args.plant, args.robot, args.adapt, args.duration)
    )
    pushes: tuple[Push, ...] = tuple(args.push or ())  # argparse's type=_push made them
    if args.no_push and pushes:
        raise InputError("--no-push: contradicts --push")
    if not pushes and default_run and not args.no_push:
        pushes = tuple(parse_push(p) for p in DEFAULT_PUSHES)
    plant = _choice(args.plant, DEFAULT_PLANT, "--plant")
    adapt = _choice(args.adapt, DEFAULT_ADAPT, "--adapt")
    if args.fapa_solver is not None and adapt == "none":
        raise InputError("--fapa-solver: no FAPA runs with --adapt none")
    if plant == "template" and (args.sensing is not None or args.seed is not None):
        raise InputError("--sensing/--seed: the template plant has no sensors")
    sensing = _choice(args.sensing, RunConfig.sensing, "--sensing")  # default: RunConfig's
    if args.seed is not None and sensing != "noisy":
        raise InputError("--seed: seeds the sensor noise; only with noisy sensing")
    if args.serve is None and args.web_port != 9090:
        raise InputError("--web-port: only with --serve")
    rrd = None if args.no_rrd else args.rrd
    if rrd is None and not args.no_rrd and args.connect is None and args.serve is None:
        rrd = Path("fapa.rrd")
    return RunConfig(
        scene=_choice(args.scene, DEFAULT_SCENE, "--scene"),
        plant=plant,
        robot=None if args.robot is None else _choice(args.robot, "", "--robot"),
        adapt=adapt,
        fapa_solver=_choice(args.fapa_solver, "default", "--fapa-solver"),
        pushes=pushes,
        duration=args.duration,
        rrd=rrd,
        summary=args.summary,
        mpc_solver=_choice(args.mpc_solver, "structured", "--mpc-solver"),  # type: ignore[arg-type]  # checked by run.check_config
        sensing=sensing,  # type: ignore[arg-type]  # checked by run.check_config
        seed=0 if args.seed is None else args.seed,
        stop_on_infeasible=True if args.stop_on_infeasible else None,
        replan=not args.no_replan,
        connect=args.connect,
        **({} if args.fapa_budget_ms is None else {"fapa_budget_ms": args.fapa_budget_ms}),
    )


def _progress(config: Any, end: float) -> Any:
    """A tqdm bar over the simulated time on a terminal's stderr, else None."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(
        total=round(end, 2), desc="simulated", unit="s", file=sys.stderr, leave=False, delay=1.0
    )


def _cmd_run(args: argparse.Namespace) -> int:
    import dataclasses

    from fapa.run import prepare, run

    config = _run_config(args)
    served = None
    if args.serve is not None:
        from fapa.viz.live import parse_address, serve

        parse_address(args.serve)
        prepare(config)  # every input is checked before the server starts
        served = serve(args.serve, args.web_port)
        config = dataclasses.replace(config, connect=served.url)
        print(f"serving the run: web viewer {served.web_url}, or rerun --connect {served.url}")
    try:
        _, _, _, plan = prepare(config)
        end = config.duration if config.duration is not None else plan.duration
        bar = _progress(config, end)
        on_tick = None if bar is None else (lambda rec: bar.update(round(rec.t, 2) - bar.n))
        try:
            result = run(config, on_tick=on_tick)
        finally:
            if bar is not None:
                bar.close()
        summary = result.summary
        print(_summary_line(summary))
        if summary.get("rrd"):
            print(f"recording: {summary['rrd']}")
        if summary["outcome"] == "error":
            print(f"fapa: the run ended in error: {summary['reason']}", file=sys.stderr)
        if summary.get("recording_error"):
            print(f"fapa: the recording failed: {summary['recording_error']}", file=sys.stderr)
            return EXIT_INTERNAL
        if served is not None:
            print(f"the run is served at {served.web_url}; Ctrl-C to stop", flush=True)
            try:
                signal.pause()
            except KeyboardInterrupt:
                print("fapa: stopped serving", file=sys.stderr)
        return EXIT_OK
    finally:
        if served is not None:
            served.stop()


def _cmd_sweep(args: argparse.Namespace) -> int:
    from fapa.sweep import load_spec, run_sweep

    spec = load_spec(args.spec)
    result = run_sweep(
        spec,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        scheduler_timeout=args.scheduler_timeout,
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


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fapa`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error (already printed)
        return exc.code if isinstance(exc.code, int) else EXIT_INPUT
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
    )
    previous = signal.signal(signal.SIGTERM, _interrupt)  # SIGTERM cleans up as Ctrl-C does
    try:
        return _command(parser, args)
    except InputError as exc:
        print(f"fapa: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except FapaError as exc:
        print(f"fapa: internal error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_INTERNAL
    except OSError as exc:  # a full disk, a folder removed under a run: no traceback
        where = f": {exc.filename}" if exc.filename else ""
        print(f"fapa: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_INTERNAL
    except KeyboardInterrupt:
        print("fapa: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        atomic.discard_pending()
        signal.signal(signal.SIGTERM, previous)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _command(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
