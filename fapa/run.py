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
from fapa.adaptation import DEFAULT_BUDGET_MS, AdaptationLoop, AdaptInput
from fapa.errors import FapaError, InputError
from fapa.mpc import IsMpc, LipState, MpcParams, MpcProblem, MpcResult, MpcSolver
from fapa.plan import Plan
from fapa.planner.replan import Replanner, ReplanParams
from fapa.robot import RobotParams, available_robots, load_robot
from fapa.scene import Scene, generated_world, load_scene
from fapa.sim.plant import Command, Plant, make_plant
from fapa.sim.push import Push
from fapa.sim.sensors import SENSINGS, Sensing
from fapa.swing import FootReferences
from fapa.telemetry import SoleFrame, TickRecord
from fapa.world import World

log = logging.getLogger(__name__)

PUSH_WINDOW = 0.2
"""Time after a push's end over which its estimated velocity change is summed [s]."""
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
        walk: _Walk,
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
        walk = _Walk(config, robot, params, plan, plant, adaptation, recorder, keep_ticks, on_tick)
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


class _Walk:
    """The closed loop of one run, tick by tick (see the module docstring)."""

    def __init__(
        self,
        config: RunConfig,
        robot: RobotParams,
        params: MpcParams,
        plan: Plan,
        plant: Plant,
        adaptation: AdaptationLoop | None,
        recorder: Any,
        keep_ticks: bool,
        on_tick: Callable[[TickRecord], None] | None,
    ) -> None:
        self.config, self.params, self.plant = config, params, plant
        self.plan = self.candidate = plan
        self.adaptation, self.recorder = adaptation, recorder
        self.keep_ticks, self.on_tick = keep_ticks, on_tick
        self.mpc = IsMpc(params, solver=config.mpc_solver)
        self.stabilizer = plant.stabilizer(params.eta, params.dt)
        com0, _ = plant.measure_com()
        self.reference = LipState(com0, np.zeros(3), plan.anchor(0).copy())
        self.feet = FootReferences(plan, robot.swing_height, robot.swing_lift)
        self.relax = not config.stops_on_infeasible
        self.outcome, self.reason = "completed", ""
        self.solve_ms: list[float] = []
        self.infeasible = 0
        self.first_infeasible: float | None = None
        self.worst_margin = math.inf
        self.split = {"mpc": 0.0, "fapa": 0.0, "plant": 0.0, "recording": 0.0}
        self.ticks: list[TickRecord] = []
        self.overrides: list[tuple[float, int, Plan]] = []
        self.adapted: range | None = None
        self.push_dv = [np.zeros(3) for _ in config.pushes]
        self.replanner: Replanner | None = None
        self._pushed = np.zeros(3)

    def tick(self, k: int, t: float) -> bool:
        """One control tick at time ``t`` [s]; False when the run ends here."""
        dt = self.params.dt
        com, vel = self.plant.measure_com()
        reference = self.stabilizer.reference(self.reference, com, vel, self._pushed)
        state = self.stabilizer.gait_state(com, vel, reference)
        t0 = time.perf_counter()
        problem = self.mpc.build(state, self.plan, t)
        self.split["mpc"] += time.perf_counter() - t0
        problem = self._adapt(k, t, state, problem)
        t0 = time.perf_counter()
        result = self.mpc.solve(problem, relax=self.relax)
        self.split["mpc"] += time.perf_counter() - t0
        self.solve_ms.append(result.solve_time * 1e3)
        if not result.found:
            self.infeasible += 1
            self.first_infeasible = t if self.first_infeasible is None else self.first_infeasible
            self.worst_margin = min(self.worst_margin, result.feasibility.margin)
        if not result.usable:
            self.outcome = "infeasible"
            self.reason = (
                f"IS-MPC QP infeasible at t={t:.2f} s (axes {', '.join(result.status)}; "
                f"margins {np.array2string(result.feasibility.margins, precision=4)} m)"
            )
            return False
        self.reference = reference.advanced(self.params.eta, result.zmp_velocity, dt)
        support = self.feet.update(self.plan, t + dt, dt)
        f = self.feet.feet
        command = Command(
            result.zmp_velocity, reference, self.reference, f["left"], f["right"], support
        )
        t1 = time.perf_counter()
        self.plant.step(command, dt)
        self.split["plant"] += time.perf_counter() - t1
        fell = self.plant.failure()
        if fell:
            self.outcome, self.reason = "fell", f"fell at t={t + dt:.2f} s: {fell}"
            return False
        # what the plant attributes to external forces over this tick: for the
        # stabilizer at the next tick, and summed over each push and the PUSH_WINDOW
        # after it (an estimator takes a while)
        self._pushed = self.plant.pushed_velocity()
        for i, p in enumerate(self.config.pushes):
            if p.t < t + dt and t < p.t_end + PUSH_WINDOW:
                self.push_dv[i] += self._pushed
        if self.recorder is not None or self.keep_ticks or self.on_tick is not None:
            t2 = time.perf_counter()
            self._record(k, t + dt, problem, result, support)
            self.split["recording"] += time.perf_counter() - t2
        return True

    def _adapt(self, k: int, t: float, state: LipState, problem: MpcProblem) -> MpcProblem:
        """Run FAPA when due; the problem on the overridden plan when it adapted."""
        fapa = self.adaptation
        if fapa is None or not fapa.due(k, problem.feasibility.margin):
            return problem
        tf = time.perf_counter()
        new_plan, res = fapa.step(AdaptInput(state, self.plan, self.candidate, t))
        self.split["fapa"] += time.perf_counter() - tf
        if self.recorder is not None:
            self.recorder.log_fapa(t, res.solve_time * 1e3, res.found, new_plan is not self.plan)
        rp = self.replanner
        stale = rp is not None and new_plan is not self.plan
        if rp is not None and (
            not res.found or (stale and rp.stale(new_plan, self.candidate, res.l))
        ):
            replanned = self._replan(t, state, new_plan, problem if new_plan is self.plan else None)
            if replanned is not None:
                return replanned
        if new_plan is self.plan:
            return problem
        self.plan = new_plan
        if self.keep_ticks:
            self.overrides.append((t, res.l, new_plan))
        self.adapted = range(res.l, res.l + len(res.subplan))
        if self.recorder is not None:
            self.recorder.log_plan(t, new_plan, new_plan.executed(t), self.adapted)
        return self.mpc.build(state, new_plan, t)

    def _replan(
        self, t: float, state: LipState, plan: Plan, problem: MpcProblem | None
    ) -> MpcProblem | None:
        """The IS-MPC problem on a new candidate from the footstep being stepped to.

        None when there is no replanner or no new candidate, or when the new
        candidate's problem is less feasible (a smaller margin of (9)) than
        ``plan``'s (``problem``, or built here): a candidate planned from the
        terrain alone must not replace a plan FAPA adapted to the state.
        """
        rp = self.replanner
        if rp is None:
            return None
        tp = time.perf_counter()
        out = rp.replan(plan, t)
        self.split["planner"] = self.split.get("planner", 0.0) + time.perf_counter() - tp
        if out is None:
            return None
        replanned = self.mpc.build(state, out[0], t)
        current = problem if problem is not None else self.mpc.build(state, plan, t)
        if replanned.feasibility.margin < current.feasibility.margin:
            rp.reject()
            return None
        self.plan = self.candidate = out[0]
        if self.keep_ticks:
            self.overrides.append((t, out[1], out[0]))
        self.adapted = None
        if self.recorder is not None:
            self.recorder.log_replan(t, out[0], out[1])
            self.recorder.log_plan(t, out[0], out[0].executed(t))
        return replanned

    def _record(
        self, k: int, t: float, problem: MpcProblem, result: MpcResult, support: str
    ) -> None:
        """The tick record: to the list, the callback and the recording."""
        com, vel = self.plant.measure_com()
        f = self.feet.feet
        rec = TickRecord(
            t=t,
            com=com,
            com_velocity=vel,
            zmp=self.reference.zmp.copy(),
            capture_point=com + vel / self.params.eta,
            box_centre=problem.point_to_world(problem.centres[0]),  # one tick ahead
            box_size=np.asarray(self.params.box),
            box_yaw=problem.yaw,
            zmp_prediction=result.zmp_prediction[::10],
            soles=tuple(
                SoleFrame(s, f[s].position.copy(), f[s].yaw, support in ("double", s))
                for s in ("left", "right")
            ),
            mpc_solve_ms=result.solve_time * 1e3,
            margins=result.feasibility.margins.copy(),
            com_reference=self.reference.com.copy(),
            **self.plant.annotate(),
        )
        if self.keep_ticks:
            self.ticks.append(rec)
        if self.on_tick is not None:
            self.on_tick(rec)
        rr = self.recorder
        if rr is None:
            return
        rr.log_tick(rec)
        for p in self.config.pushes:
            if p.overlap(t - self.params.dt, t) > 0.0:
                force = self.plant.mass * p.magnitude
                rr.log_push(t, p, com, force=force)
        if k % 10 == 0:
            rr.log_plan(t, self.plan, self.plan.executed(t - self.params.dt), self.adapted)
            rr.log_timing(t, self.candidate, self.plan)


def _summary(
    config: RunConfig, scene: str, robot: RobotParams, walk: _Walk, t: float, wall: float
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
