"""One run: a scene, a plant, an adaptation mode and pushes, closed loop at 100 Hz.

The loop (DESIGN.md §1): every 10 ms IS-MPC is built from the measured CoM
state and the current plan and solved; its first ZMP velocity drives the
template plant directly, or gives the CoM reference of the full-body plant's
kinematic controller. FAPA, when enabled, runs every 100 ms before the MPC and
overrides the plan. A run ends ``completed``, ``infeasible`` (an IS-MPC QP had
no solution: the run stops there), ``fell`` (full-body plants) or ``error``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from fapa import atomic, checks
from fapa.adaptation import AdaptationLoop
from fapa.errors import FapaError, InputError
from fapa.estimator import ComEstimator
from fapa.mpc import IsMpc, LipState, MpcParams
from fapa.plan import Plan
from fapa.robot import RobotParams, available_robots, load_robot
from fapa.scene import Scene, load_scene
from fapa.sim.plant import Command, Plant
from fapa.sim.push import Push
from fapa.sim.sensors import SENSINGS, Sensing
from fapa.sim.template import TemplateRunPlant
from fapa.swing import SwingState, swing_step
from fapa.telemetry import SoleFrame, TickRecord
from fapa.world import World

log = logging.getLogger(__name__)

PUSH_WINDOW = 0.1
"""Time after a push's end over which its estimated velocity change is summed [s]."""
OUTCOMES = ("completed", "infeasible", "fell", "error")
ADAPT_MODES = ("none", "f-fapa", "v-fapa")


@dataclass(frozen=True)
class RunConfig:
    """What to run.

    Attributes:
        scene: shipped scene name or path to a scene file.
        plant: ``"template"`` (3D LIP) or a full-body robot name (``"talos"``).
        robot: gait parameters to use; default: the plant's robot (template
            robot for the template plant).
        adapt: ``"none"``, ``"f-fapa"`` or ``"v-fapa"``.
        fapa_solver: FAPA solver name (``"default"`` picks the fastest exact one).
        pushes: pushes to apply.
        duration: stop after this sim time [s]; default: the plan's end.
        rrd: write a rerun recording here.
        summary: write the summary JSON here.
        mpc_backend: IS-MPC QP backend (see :data:`fapa.mpc.BACKENDS`).
        sensing: ``"noisy"`` or ``"ideal"`` sensors of a full-body plant.
        seed: seed of the sensor noise.
        stop_on_infeasible: end the run at the first infeasible IS-MPC QP (the
            paper's criterion); default: on the template plant only. Otherwise
            the least-violation solution is applied and physics decides.
        connect: stream the run live to the rerun viewer or server at this
            gRPC URL (``rerun+http://HOST:PORT/proxy``), beside ``rrd``.
    """

    scene: str = "empty"
    plant: str = "template"
    robot: str | None = None
    adapt: str = "none"
    fapa_solver: str = "default"
    pushes: tuple[Push, ...] = ()
    duration: float | None = None
    rrd: Path | None = None
    summary: Path | None = None
    mpc_backend: str = "structured"
    sensing: Sensing = "ideal"
    seed: int = 0
    stop_on_infeasible: bool | None = None
    connect: str | None = None

    @property
    def stops_on_infeasible(self) -> bool:
        """Whether an infeasible IS-MPC QP ends this run."""
        if self.stop_on_infeasible is None:
            return self.plant == "template"
        return self.stop_on_infeasible


@dataclass
class RunResult:
    """A finished run.

    Attributes:
        summary: the summary (what the JSON holds).
        ticks: the tick records, when kept.
        plan: the plan as executed (after every override).
        candidate: the candidate plan.
        world: the world.
        overrides: (time [s], first index l, plan after the override) of every
            plan override, when ticks are kept.
    """

    summary: dict[str, Any]
    ticks: list[TickRecord] = field(default_factory=list)
    overrides: list[tuple[float, int, Plan]] = field(default_factory=list)
    plan: Plan | None = None
    candidate: Plan | None = None
    world: World | None = None


def _stats(values: list[float]) -> dict[str, float]:
    if not values:
        return {"median": 0.0, "p90": 0.0, "max": 0.0, "mean": 0.0, "std": 0.0}
    a = np.asarray(values)
    return {
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "max": float(a.max()),
        "mean": float(a.mean()),
        "std": float(a.std()),
    }


def resolve_robot(config: RunConfig) -> RobotParams:
    """The gait parameters of a run: ``config.robot``, else the plant's robot."""
    name = config.robot or ("template" if config.plant == "template" else config.plant)
    return load_robot(name)


MAX_SEED = 2**32 - 1
"""Largest sensor-noise seed."""
MIN_DURATION = 0.01
"""Shortest run: one control tick [s]."""


def check_config(config: RunConfig) -> None:
    """Refuse a bad configuration before anything runs or is written.

    Checks the names (plant, robot, adaptation mode and solver, IS-MPC
    backend, sensing), the robot file (for a full-body plant also its
    ``[model]``, ``[sensing]`` and ``[estimator]`` tables), the duration in
    [:data:`MIN_DURATION`, :data:`fapa.checks.MAX_SIM_TIME`], the seed in [0, :data:`MAX_SEED`],
    the live-view URL, and the output paths (writable, distinct from each
    other and from the scene file).

    Raises:
        InputError: naming the option or field.
    """
    from fapa.adaptation.names import SOLVERS, check_names
    from fapa.mpc import BACKENDS
    from fapa.scene import scene_path

    plants = ["template", *[r for r in available_robots() if r != "template"]]
    if config.plant not in plants:
        raise InputError(f"unknown plant {config.plant!r}; available: {', '.join(plants)}")
    if config.adapt not in ADAPT_MODES:
        raise InputError(
            f"unknown adaptation {config.adapt!r}; available: {', '.join(ADAPT_MODES)}"
        )
    if config.adapt != "none":
        check_names(config.adapt, config.fapa_solver)
    elif not any(config.fapa_solver in names for names in SOLVERS.values()):
        valid = sorted({n for names in SOLVERS.values() for n in names})
        raise InputError(
            f"unknown FAPA solver {config.fapa_solver!r}; available: {', '.join(valid)}"
        )
    if config.mpc_backend not in BACKENDS:
        raise InputError(
            f"unknown IS-MPC backend {config.mpc_backend!r}; available: {', '.join(BACKENDS)}"
        )
    if config.sensing not in SENSINGS:
        raise InputError(f"unknown sensing {config.sensing!r}; available: {', '.join(SENSINGS)}")
    if config.duration is not None:
        checks.number(config.duration, "duration", MIN_DURATION, checks.MAX_SIM_TIME)
    checks.integer(config.seed, "seed", 0, MAX_SEED)
    robot = resolve_robot(config)
    if config.plant != "template":
        _check_full_body(robot)
    if config.connect is not None:
        from fapa.viz.live import check_url

        check_url(config.connect)
    scene = scene_path(config.scene)
    checks.check_paths(
        {"--rrd": config.rrd, "--summary": config.summary},
        {"the scene file": scene, "the robot file": robot.folder / "robot.toml"},
    )


def _check_full_body(robot: RobotParams) -> None:
    """The full-body tables of a robot file, read as the plant will read them."""
    from fapa.errors import RobotError
    from fapa.estimation.estimator import estimator_params
    from fapa.sim.mjcf import model_config
    from fapa.sim.sensors import sensing_params

    try:
        model_config(robot)
        sensing_params(robot.extra, robot.name)
        estimator_params(robot.extra, robot.name)
    except (TypeError, ValueError, KeyError) as exc:
        raise RobotError(f"robots/{robot.name}/robot.toml: malformed field: {exc}") from exc


def prepare(config: RunConfig) -> tuple[RobotParams, Scene, World, Plan]:
    """Check a run and build what it runs on: (robot, scene, world, candidate plan).

    Raises:
        InputError: :func:`check_config`'s, a scene that does not build for the
            robot, or a push that does not end before the run does.
    """
    check_config(config)
    robot = resolve_robot(config)
    scene = load_scene(config.scene)
    world, plan = scene.build(robot)
    end = config.duration if config.duration is not None else plan.duration
    for p in config.pushes:
        if p.t_end > end + 1e-9:
            raise InputError(
                f"push {p.spec()} ends at {p.t_end:g} s, after the run ends ({end:g} s"
                f"{'' if config.duration is not None else ': the end of the plan'})"
            )
    return robot, scene, world, plan


def _atomic_write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_text(path, text)


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    """Write the summary JSON atomically (complete or absent)."""
    _atomic_write_text(path, json.dumps(summary, indent=2, sort_keys=False) + "\n")


def run(
    config: RunConfig,
    keep_ticks: bool = False,
    on_tick: Callable[[TickRecord], None] | None = None,
) -> RunResult:
    """Run one closed-loop simulation.

    Bad input raises :class:`fapa.errors.InputError` before anything runs or is
    written; everything that happens once the run started (an infeasible QP, a
    fall, a solver or internal failure) is a recorded outcome.

    Args:
        config: what to run.
        keep_ticks: keep every :class:`TickRecord` in the result.
        on_tick: called with each tick record.
    """
    # The MPC's matrices are small: multi-threaded BLAS only adds contention
    # (measured: solve-time spikes of 10-50 ms on 2 cores). One thread per run.
    with threadpool_limits(limits=1, user_api="blas"), _mujoco_log(config.plant != "template"):
        return _run(config, keep_ticks, on_tick)


@contextlib.contextmanager
def _mujoco_log(full_body: bool) -> Iterator[None]:
    """MuJoCo's warnings go to logging, not to stdout and ``MUJOCO_LOG.TXT`` in the cwd."""
    if not full_body:
        yield
        return
    import mujoco

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: log.info("MuJoCo: %s", message.strip()))
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def _run(
    config: RunConfig,
    keep_ticks: bool,
    on_tick: Callable[[TickRecord], None] | None,
) -> RunResult:
    robot, scene, world, plan = prepare(config)
    params = MpcParams.for_robot(robot)
    mpc = IsMpc(params, backend=config.mpc_backend)
    adaptation = (
        AdaptationLoop.create(robot, world, params, config.adapt, config.fapa_solver, plan)
        if config.adapt != "none"
        else None
    )

    recorder = None
    if config.rrd is not None or config.connect is not None:
        from fapa.viz import RunRecorder  # rerun only when a recording is asked for

        recorder = RunRecorder(
            None if config.rrd is None else Path(config.rrd),
            connect=config.connect,
            foot_length=robot.foot_length,
            foot_width=robot.foot_width,
        )
        recorder.log_world(world)
        recorder.log_candidate_plan(plan)

    a0 = plan.anchor(0)
    lip = LipState(np.array([a0[0], a0[1], a0[2] + params.rest_height]), np.zeros(3), a0.copy())
    plant: Plant
    if config.plant == "template":
        plant = TemplateRunPlant(params.eta, lip, config.pushes)
        estimator = ComEstimator(params.eta)
    else:
        from fapa.sim.fullbody import FullBodyRunPlant

        fb = FullBodyRunPlant(
            robot, scene.blocks, plan, config.pushes, sensing=config.sensing, seed=config.seed
        )
        plant = fb
        com0, _ = fb.measure_com()
        lip = LipState(com0, np.zeros(3), a0.copy())
        est = robot.extra.get("observer", {})
        estimator = ComEstimator(
            params.eta,
            float(est.get("gain", 0.05)),
            float(est.get("reset_threshold", 0.02)),
        )
        if recorder is not None:
            recorder.log_robot_meshes(fb.body_meshes())

    end_time = config.duration if config.duration is not None else plan.duration
    steps_planned = len(plan.steps) - 2
    n_ticks = math.floor(end_time / params.dt + 1e-9)
    candidate = plan
    feet = {f.side: SwingState.at_rest(f.position, f.theta) for f in (plan.steps[0], plan.steps[1])}
    swing_from_z = 0.0
    solve_ms: list[float] = []
    infeasible = 0
    first_infeasible: float | None = None
    worst_margin = math.inf
    relax = not config.stops_on_infeasible
    outcome, reason = "completed", ""
    t = 0.0
    ticks: list[TickRecord] = []
    split = {"mpc": 0.0, "fapa": 0.0, "plant": 0.0, "recording": 0.0}
    adapted_range: range | None = None
    overrides: list[tuple[float, int, Plan]] = []
    pushes = list(config.pushes)
    # Per push: the CoM velocity change the LIP did not predict, summed over the
    # ticks the push overlaps (exactly A·duration on the template plant).
    push_dv = [np.zeros(3) for _ in pushes]
    wall0 = time.perf_counter()
    k = 0
    try:
        for k in range(n_ticks):
            t = k * params.dt
            com, vel = plant.measure_com()
            # A full-body plant estimates the CoM velocity change that external
            # forces caused over the last tick (what its contact forces do not
            # explain): it goes to the estimate in full, so a push reaches the MPC.
            pushed = getattr(plant, "external_velocity_change", None)
            state, _ = estimator.update(lip, com, vel, pushed() if pushed and k > 0 else None)
            if config.plant != "template":
                # the vertical CoM of a position-controlled robot is the kinematic
                # controller's to track (on the estimate): IS-MPC keeps its own
                state.com[2], state.com_velocity[2] = lip.com[2], lip.com_velocity[2]
            t0 = time.perf_counter()
            problem = mpc.build(state, plan, t)
            split["mpc"] += time.perf_counter() - t0
            if adaptation is not None and adaptation.due(k, problem.feasibility.margin):
                tf = time.perf_counter()
                new_plan, res = adaptation.step(state, plan, candidate, t)
                split["fapa"] += time.perf_counter() - tf
                if recorder is not None:
                    recorder.log_fapa(t, res.solve_time * 1e3, res.found, new_plan is not plan)
                if new_plan is not plan:
                    plan = new_plan
                    if keep_ticks:
                        overrides.append((t, res.l, plan))
                    problem = mpc.build(state, plan, t)
                    adapted_range = range(res.l, res.l + len(res.subplan))
                    if recorder is not None:
                        recorder.log_plan(t, plan, _executed(plan, t), adapted_range)
            t0 = time.perf_counter()
            result = mpc.solve(problem, relax=relax)
            split["mpc"] += time.perf_counter() - t0
            solve_ms.append(result.solve_time * 1e3)
            if not result.found:
                infeasible += 1
                first_infeasible = t if first_infeasible is None else first_infeasible
                worst_margin = min(worst_margin, result.feasibility.margin)
            if not result.usable:
                outcome = "infeasible"
                reason = (
                    f"IS-MPC QP infeasible at t={t:.2f} s (axes {', '.join(result.status)}; "
                    f"margins {np.array2string(result.feasibility.margins, precision=4)} m)"
                )
                break
            lip = state.advanced(params.eta, result.zmp_velocity, params.dt)
            # Feet references.
            phase = plan.phase_at(t + params.dt)
            lstep = phase.step
            support = "double"
            if not phase.in_double_support and lstep < len(plan.steps) - 1:
                sup = plan.steps[lstep]
                swing_f = plan.steps[lstep - 1]
                target = plan.steps[lstep + 1]
                support = sup.side
                elapsed = phase.t_in_phase - params.dt
                if elapsed < 1e-9:
                    feet[swing_f.side] = SwingState.at_rest(swing_f.position, swing_f.theta)
                    swing_from_z = swing_f.z
                feet[swing_f.side] = swing_step(
                    feet[swing_f.side],
                    swing_from_z,
                    target.position,
                    target.theta,
                    robot.swing_height,
                    max(elapsed, 0.0),
                    sup.t_ss,
                    params.dt,
                )
                feet[sup.side] = SwingState.at_rest(sup.position, sup.theta)
            else:
                for f in (plan.steps[lstep - 1], plan.steps[lstep]):
                    feet[f.side] = SwingState.at_rest(f.position, f.theta)
            command = Command(result.zmp_velocity, state, lip, feet["left"], feet["right"], support)
            t1 = time.perf_counter()
            plant.step(command, params.dt)
            split["plant"] += time.perf_counter() - t1
            fell = plant.failure()
            if fell:
                outcome, reason = "fell", f"fell at t={t + params.dt:.2f} s: {fell}"
                break
            pushed_dv = plant.pushed_velocity()
            for i, p in enumerate(pushes):
                if p.overlap(t, t + params.dt + PUSH_WINDOW) > 0.0:
                    # what the plant attributes to external forces, over the push
                    # and the PUSH_WINDOW after it (an estimator takes a while)
                    push_dv[i] += pushed_dv
            if recorder is not None or keep_ticks or on_tick is not None:
                t2 = time.perf_counter()
                com_n, vel_n = plant.measure_com()
                cp = com_n + vel_n / params.eta
                box_c = plan.box_centres(np.array([t + params.dt]))[0]
                rec = TickRecord(
                    t=t + params.dt,
                    com=com_n,
                    com_velocity=vel_n,
                    zmp=lip.zmp.copy(),
                    capture_point=cp,
                    box_centre=box_c,
                    box_size=np.asarray(params.box),
                    box_yaw=problem.yaw,
                    zmp_prediction=result.zmp_prediction[::10],
                    soles=tuple(
                        SoleFrame(s, feet[s].position.copy(), feet[s].yaw, support in ("double", s))
                        for s in ("left", "right")
                    ),
                    mpc_solve_ms=result.solve_time * 1e3,
                    margins=result.feasibility.margins.copy(),
                    com_reference=lip.com.copy(),
                    **plant.annotate(),
                )
                if keep_ticks:
                    ticks.append(rec)
                if on_tick is not None:
                    on_tick(rec)
                if recorder is not None:
                    recorder.log_tick(rec)
                    for p in pushes:
                        if p.overlap(t, t + params.dt) > 0.0:
                            recorder.log_push(
                                t + params.dt,
                                np.asarray(p.direction),
                                p.magnitude,
                                com_n,
                                p.duration,
                                force=plant.mass * p.magnitude,
                            )
                    if k % 10 == 0:
                        recorder.log_plan(t + params.dt, plan, _executed(plan, t), adapted_range)
                        recorder.log_timing(t + params.dt, candidate, plan)
                split["recording"] += time.perf_counter() - t2
        else:  # no break: the run lasted its whole duration
            t = n_ticks * params.dt
    except FapaError as exc:
        outcome, reason = "error", f"{type(exc).__name__}: {exc}"
        log.debug("run failed", exc_info=True)
    except Exception as exc:  # an internal failure is a recorded outcome, not a traceback
        outcome, reason = "error", f"internal error: {type(exc).__name__}: {exc}"
        log.debug("run failed", exc_info=True)
    wall = time.perf_counter() - wall0
    timing = getattr(getattr(plant, "plant", None), "timing", None)
    if callable(timing) and config.plant != "template":
        # The full-body plant's own split of its tick: IK and mj_step (+ servos).
        pt = timing()
        split["plant.ik"] = pt.ik
        split["plant.mj_step"] = pt.physics
    starts = plan.start_times
    steps_taken = int(sum(1 for j in range(2, len(plan.steps)) if starts[j] <= t + 1e-9))
    n_done = max(len(solve_ms), 1)
    summary: dict[str, Any] = {
        "outcome": outcome,
        "reason": reason,
        "t_end": round(t, 6),
        "scene": scene.name,
        "plant": config.plant,
        "robot": robot.name,
        "adapt": config.adapt,
        "steps_planned": steps_planned,
        "steps_taken": steps_taken,
        "mpc": {
            "backend": config.mpc_backend,
            "solves": len(solve_ms),
            "infeasible": infeasible,
            "first_infeasible_s": first_infeasible,
            "worst_margin_m": round(worst_margin, 6) if infeasible else None,
            "fallbacks": mpc.fallbacks,
            "solve_ms": {k2: round(v, 4) for k2, v in _stats(solve_ms).items()},
        },
        "fapa": adaptation.summary() if adaptation is not None else None,
        "real_time_factor": round(t / wall, 2) if wall > 0 else None,
        "wall_time_s": round(wall, 3),
        "tick_ms": {k2: round(v * 1e3 / n_done, 4) for k2, v in split.items()},
        "pushes": [
            _push_report(p, plant.mass, push_dv[i], applied=p.t_end <= t + 1e-9)
            for i, p in enumerate(pushes)
        ],
    }
    if recorder is not None:
        summary.update(close_recording(recorder, config))
    if config.summary is not None:
        write_summary(Path(config.summary), summary)
    return RunResult(
        summary=summary,
        ticks=ticks,
        overrides=overrides,
        plan=plan,
        candidate=candidate,
        world=world,
    )


def close_recording(recorder: Any, config: RunConfig) -> dict[str, Any]:
    """Finish the recording; the summary's ``rrd`` (None when it failed) and ``recording_error``.

    A recording that fails (a full disk, a lost viewer) does not lose the run:
    the summary says so and is written all the same.
    """
    try:
        recorder.close(ok=True)
    except Exception as exc:
        log.debug("recording failed", exc_info=True)
        with contextlib.suppress(Exception):
            recorder.close(ok=False)
        return {"rrd": None, "recording_error": f"{type(exc).__name__}: {exc}"}
    return {"rrd": None if config.rrd is None else str(config.rrd), "recording_error": None}


def _executed(plan: Plan, t: float) -> int:
    """Footsteps [0, n) already placed at time t [s]."""
    starts = plan.start_times
    return 2 + sum(1 for j in range(2, len(plan.steps)) if starts[j] <= t + 1e-9)


def _push_report(push: Push, mass: float, dv: np.ndarray, applied: bool) -> dict[str, Any]:
    """A push as applied: force [N], impulse [N·s] and the measured velocity change [m/s]."""
    force = mass * push.magnitude
    return {
        "spec": push.spec(),
        "t": push.t,
        "magnitude": push.magnitude,
        "direction": list(push.direction),
        "duration": push.duration,
        "applied": applied,
        "force_N": round(force, 4),
        "impulse_Ns": round(force * push.duration, 5),
        "dv_expected_mps": round(push.magnitude * push.duration, 5),
        "dv_estimated_mps": [round(float(c), 5) for c in dv],
        "dv_estimated_along_mps": round(float(dv @ np.asarray(push.direction)), 5),
    }
