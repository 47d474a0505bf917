"""One run: a scene, a plant, an adaptation mode and pushes, closed loop at 100 Hz.

Every 10 ms IS-MPC is built from the plant's CoM state — exact on the
template, estimated from the sensors on a full-body robot — and the current
plan, and solved; FAPA, when enabled, runs first (10 Hz, and at once when the
feasibility margin is gone) and overrides the plan. The first ZMP velocity
drives the template, or advances the reference pendulum of the full body's
stabilizer (:mod:`fapa.stabilizer`), whose CoM the kinematic controller
tracks. A run ends ``completed``, ``infeasible`` (the template, or with
``stop_on_infeasible``: an IS-MPC QP had no solution), ``fell`` (full-body
plants: the physics decided) or ``error``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from fapa import atomic, checks
from fapa.adaptation import DEFAULT_BUDGET_MS, AdaptationLoop
from fapa.errors import FapaError, InputError
from fapa.mpc import MpcParams, MpcSolver
from fapa.plan import Plan
from fapa.planner.replan import ReplanParams
from fapa.robot import RobotParams, available_robots, load_robot
from fapa.scene import Scene, generated_world, load_scene
from fapa.sim.plant import make_plant
from fapa.sim.push import Push
from fapa.sim.sensors import SENSINGS, Sensing
from fapa.telemetry import TickRecord
from fapa.walk import Walk
from fapa.world import World

log = logging.getLogger(__name__)

OUTCOMES = ("completed", "infeasible", "fell", "off-plan", "error")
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
        fapa_budget_ms: wall-time budget of one FAPA run [ms] (``inf``: none);
            see :class:`fapa.adaptation.AdaptationLoop`.
        pushes: pushes to apply.
        duration: stop after this sim time [s]; default: the plan's end.
        rrd: write a rerun recording here.
        summary: write the summary JSON here.
        mpc_solver: IS-MPC QP solver (see :data:`fapa.mpc.MPC_SOLVERS`).
        sensing: ``"noisy"`` or ``"ideal"`` sensors of a full-body plant.
        seed: seed of the sensor noise.
        stop_on_infeasible: end the run at the first infeasible IS-MPC QP (the
            paper's criterion); default: on the template plant only. Otherwise
            the least-violation solution is applied and physics decides.
        replan: on a scene planned to a goal (``generator = "planner"``), replan
            on-line when FAPA fails or the plan strays from the candidate.
        replan_budget_ms: wall-time limit of one replanning search [ms] (``inf``:
            none; the search's expansion limit still bounds it).
        connect: stream the run live to the rerun viewer or server at this
            gRPC URL (``rerun+http://HOST:PORT/proxy``), beside ``rrd``.
    """

    scene: str = "empty"
    plant: str = "template"
    robot: str | None = None
    adapt: str = "none"
    fapa_solver: str = "default"
    fapa_budget_ms: float = DEFAULT_BUDGET_MS
    pushes: tuple[Push, ...] = ()
    duration: float | None = None
    rrd: Path | None = None
    summary: Path | None = None
    mpc_solver: MpcSolver = "structured"
    sensing: Sensing = "noisy"
    seed: int = 0
    stop_on_infeasible: bool | None = None
    replan: bool = True
    replan_budget_ms: float = 1e3 * ReplanParams().time_limit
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
    from fapa.mpc import MPC_SOLVERS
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
    if config.mpc_solver not in MPC_SOLVERS:
        raise InputError(
            f"unknown IS-MPC solver {config.mpc_solver!r}; available: {', '.join(MPC_SOLVERS)}"
        )
    if config.sensing not in SENSINGS:
        raise InputError(f"unknown sensing {config.sensing!r}; available: {', '.join(SENSINGS)}")
    if config.duration is not None:
        checks.number(config.duration, "duration", MIN_DURATION, checks.MAX_SIM_TIME)
    checks.integer(config.seed, "seed", 0, MAX_SEED)
    ReplanParams(time_limit=config.replan_budget_ms / 1e3)  # refuses a bad budget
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
    from fapa.robot_model import model_config
    from fapa.sim.sensors import sensing_params
    from fapa.stabilizer import stabilizer_gains

    try:
        model_config(robot)
        sensing_params(robot.extra, robot.name)
        estimator_params(robot.extra, robot.name)
        stabilizer_gains(robot.extra, robot.name)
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
    scene, world, plan = _build_scene(str(config.scene), robot)
    end = config.duration if config.duration is not None else plan.duration
    for p in config.pushes:
        if p.t_end > end + 1e-9:
            raise InputError(
                f"push {p.spec()} ends at {p.t_end:g} s, after the run ends ({end:g} s"
                f"{'' if config.duration is not None else ': the end of the plan'})"
            )
    return robot, scene, world, plan


_GENERATED: dict[tuple[str, str], tuple[Scene, World, Plan]] = {}
"""Generated worlds built in this process, per (``world:KIND:SEED``, robot name)."""
GENERATED_KEEP = 8
"""Generated worlds kept built: a sweep's worker runs each world many times."""


def _build_scene(name: str, robot: RobotParams) -> tuple[Scene, World, Plan]:
    """The scene, its world and its candidate plan for the robot.

    A generated world is a function of its name, so its build (planning it
    takes tens of milliseconds) is kept for the next run of the same world;
    a scene file is read and built afresh, as it may have changed.
    """
    key = (name, robot.name)
    if key in _GENERATED:
        return _GENERATED[key]
    scene = load_scene(name)
    built = (scene, *scene.build(robot))
    if generated_world(name) is not None:
        if len(_GENERATED) >= GENERATED_KEEP:
            del _GENERATED[next(iter(_GENERATED))]
        _GENERATED[key] = built
    return built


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
    session = Session.start(config, keep_ticks, on_tick)
    session.advance()
    return session.finish()


class Session:
    """A run in progress: built by :meth:`start`, ticked by :meth:`advance`, ended by
    :meth:`finish` (what :func:`run` does in one go).

    A session stopped before its pushes act can be continued with other pushes
    (:meth:`set_pushes`): the ticks before them do not depend on them
    (:mod:`fapa.sweep.prefix` shares them between the runs of a sweep).
    """

    def __init__(
        self,
        config: RunConfig,
        robot: RobotParams,
        scene: Scene,
        world: World,
        plan: Plan,
        walk: Walk,
    ) -> None:
        self.config, self.robot, self.scene, self.world, self.walk = (
            config,
            robot,
            scene,
            world,
            walk,
        )
        self.plan = plan
        """The candidate plan the run started with."""
        end_time = config.duration if config.duration is not None else plan.duration
        self.n_ticks = math.floor(end_time / walk.params.dt + 1e-9)
        """Ticks of the whole run."""
        self.k = 0
        """The next tick."""
        self.t = 0.0
        """Time reached [s]."""
        self.ended = False
        """The run has ended (an outcome other than running to the next tick)."""
        self.wall = 0.0
        """Wall time of the ticks so far [s]."""

    @classmethod
    def start(
        cls,
        config: RunConfig,
        keep_ticks: bool = False,
        on_tick: Callable[[TickRecord], None] | None = None,
    ) -> Session:
        """Check and build a run (:func:`prepare`), its plant, adaptation and recording."""
        robot, scene, world, plan = prepare(config)
        params = MpcParams.for_robot(robot)
        adaptation = (
            AdaptationLoop.create(
                robot, world, params, config.adapt, config.fapa_solver, plan, config.fapa_budget_ms
            )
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
        plant = make_plant(
            config.plant, robot, scene, plan, config.pushes, params.eta, config.sensing, config.seed
        )
        if recorder is not None:
            meshes = plant.meshes()
            if meshes:
                recorder.log_robot_meshes(meshes)
        walk = Walk(config, robot, params, plan, plant, adaptation, recorder, keep_ticks, on_tick)
        if config.replan and adaptation is not None:
            replan = ReplanParams(time_limit=config.replan_budget_ms / 1e3)
            walk.replanner = scene.replanner(world, robot, replan)
        return cls(config, robot, scene, world, plan, walk)

    def set_pushes(self, pushes: tuple[Push, ...]) -> None:
        """Replace the run's pushes by ``pushes``; none may start before the next tick.

        Raises:
            InputError: a push that starts before the next tick, or ends after
                the run does.
        """
        walk, dt = self.walk, self.walk.params.dt
        for p in pushes:
            if p.t < self.k * dt - 1e-9 or p.t_end > self.n_ticks * dt + 1e-9:
                raise InputError(
                    f"push {p.spec()} does not lie between the next tick "
                    f"({self.k * dt:g} s) and the end of the run ({self.n_ticks * dt:g} s)"
                )
        self.config = walk.config = replace(self.config, pushes=pushes)
        walk.push_dv = [np.zeros(3) for _ in pushes]
        walk.plant.set_pushes(pushes)

    def advance(self, until: int | None = None) -> None:
        """Run the ticks up to ``until`` (default: the end); a failure is a recorded outcome."""
        walk, dt = self.walk, self.walk.params.dt
        stop = self.n_ticks if until is None else min(until, self.n_ticks)
        wall0 = time.perf_counter()
        try:
            while not self.ended and self.k < stop:
                self.t = self.k * dt
                if not walk.tick(self.k, self.t):
                    self.ended = True
                    break
                self.k += 1
            if not self.ended and self.k == self.n_ticks:  # the run lasted its whole duration
                self.ended = True
                self.t = self.n_ticks * dt
                done = self.t >= self.plan.duration - 1e-9
                off = walk.plant.off_plan(walk.plan) if done else None
                if off is not None:
                    walk.outcome, walk.reason = "off-plan", f"at the end of the plan {off}"
        except FapaError as exc:
            self.ended = True
            walk.outcome, walk.reason = "error", f"{type(exc).__name__}: {exc}"
            log.debug("run failed", exc_info=True)
        except Exception as exc:  # an internal failure is a recorded outcome, not a traceback
            self.ended = True
            walk.outcome, walk.reason = "error", f"internal error: {type(exc).__name__}: {exc}"
            log.debug("run failed", exc_info=True)
        self.wall += time.perf_counter() - wall0

    def finish(self) -> RunResult:
        """The summary (written when the config asks), the recording closed, the result."""
        walk, config = self.walk, self.config
        summary = _summary(config, self.scene.name, self.robot, walk, self.t, self.wall)
        if walk.recorder is not None:
            summary.update(close_recording(walk.recorder, config))
        if config.summary is not None:
            write_summary(Path(config.summary), summary)
        return RunResult(
            summary=summary,
            ticks=walk.ticks,
            overrides=walk.overrides,
            plan=walk.plan,
            candidate=walk.candidate,
            world=self.world,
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


def _summary(
    config: RunConfig, scene: str, robot: RobotParams, walk: Walk, t: float, wall: float
) -> dict[str, Any]:
    """The run's summary (what the JSON holds)."""
    split = dict(walk.split)
    split.update(walk.plant.timing())
    n_done = max(len(walk.solve_ms), 1)
    return {
        "outcome": walk.outcome,
        "reason": walk.reason,
        "t_end": round(t, 6),
        "scene": scene,
        "plant": config.plant,
        "robot": robot.name,
        "adapt": config.adapt,
        "sensing": config.sensing if config.plant != "template" else None,
        "steps_planned": len(walk.candidate.steps) - 2,
        "steps_taken": walk.plant.steps_taken(walk.plan, t),
        "mpc": {
            "solver": config.mpc_solver,
            "solves": len(walk.solve_ms),
            "infeasible": walk.infeasible,
            "first_infeasible_s": walk.first_infeasible,
            "worst_margin_m": round(walk.worst_margin, 6) if walk.infeasible else None,
            "fallbacks": walk.mpc.fallbacks,
            "solve_ms": {k: round(v, 4) for k, v in _stats(walk.solve_ms).items()},
        },
        "fapa": walk.adaptation.summary() if walk.adaptation is not None else None,
        "planner": walk.replanner.summary() if walk.replanner is not None else None,
        "estimation": walk.plant.estimation(),
        "real_time_factor": round(t / wall, 2) if wall > 0 else None,
        "wall_time_s": round(wall, 3),
        "tick_ms": {k: round(v * 1e3 / n_done, 4) for k, v in split.items()},
        "pushes": [
            _push_report(p, walk.plant.mass, walk.push_dv[i], applied=p.t_end <= t + 1e-9)
            for i, p in enumerate(config.pushes)
        ],
    }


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
