"""Cases of a sweep: every combination of its lists, checked against the scenes and plants.

A case is a run without its push magnitude; a run is identified by a stable
hash of its case and magnitude (:meth:`Case.run_id`), which does not include
the code.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from fapa.errors import FapaError, InputError
from fapa.sweep.bisection import Bisection
from fapa.sweep.spec import SweepSpec

if TYPE_CHECKING:
    from fapa.mpc import MpcSolver
    from fapa.plan import Plan
    from fapa.run import RunConfig
    from fapa.scene import Scene

FORMAT_VERSION = 1
"""Version of the run identity and row format (part of every run id)."""


@dataclass(frozen=True)
class Case:
    """One case of a sweep: everything of a run except the push magnitude.

    Attributes:
        scene: scene name or path, as in the spec.
        plant: plant name.
        robot: gait parameters used (resolved).
        adapt: adaptation mode.
        fapa_solver: FAPA solver name.
        mpc_solver: IS-MPC QP solver.
        direction: push direction, unit vector (3,).
        t_nominal: push time before the seed's offset [s].
        t_push: push start time [s].
        phase: gait phase of the push, or None when times were given.
        phase_step: footstep the phase refers to, or None.
        seed: seed.
        push_duration: push duration [s].
        stop_time: sim time the run stops at [s]; None: the end of the plan.
        magnitudes: magnitudes to run [m/s²], or None.
        bisection: bisection bounds, or None.
        replan: on-line replanning on a scene planned to a goal.
    """

    scene: str
    plant: str
    robot: str
    adapt: str
    fapa_solver: str
    mpc_solver: str
    direction: tuple[float, float, float]
    t_nominal: float
    t_push: float
    phase: float | None
    phase_step: int | None
    seed: int
    push_duration: float
    stop_time: float | None
    magnitudes: tuple[float, ...] | None = None
    bisection: Bisection | None = None
    replan: bool = True

    @property
    def label(self) -> str:
        """The adaptation mode as the tables name it (:func:`mode_label`)."""
        return mode_label(self.adapt, self.replan)

    @property
    def azimuth_deg(self) -> float:
        """Direction of the push in the horizontal plane, from +x, in [0, 360) [deg]."""
        a = math.degrees(math.atan2(self.direction[1], self.direction[0])) % 360.0
        return round(a, 9) % 360.0

    def _key(self) -> dict[str, Any]:
        # replanning off is part of the identity; on (the default) adds nothing, so
        # runs recorded before the field existed keep their ids
        extra = {} if self.replan else {"replan": False}
        return {
            **extra,
            "format": FORMAT_VERSION,
            "scene": self.scene,
            "plant": self.plant,
            "robot": self.robot,
            "adapt": self.adapt,
            "fapa_solver": self.fapa_solver,
            "mpc_solver": self.mpc_solver,
            "direction": [round(c, 12) for c in self.direction],
            "t_nominal": round(self.t_nominal, 12),
            "t_push": round(self.t_push, 12),
            "phase": None if self.phase is None else round(self.phase, 12),
            "phase_step": self.phase_step,
            "seed": self.seed,
            "push_duration": round(self.push_duration, 12),
            "stop_time": None if self.stop_time is None else round(self.stop_time, 12),
        }

    @property
    def case_id(self) -> str:
        """Stable hash of the case (not of its magnitudes)."""
        return _hash(self._key())

    def run_id(self, magnitude: float) -> str:
        """Stable hash of the case and one magnitude [m/s²]: the identity of a run."""
        return _hash({**self._key(), "magnitude": round(float(magnitude), 12)})

    def config(self, magnitude: float, rrd: Path | None = None) -> RunConfig:
        """The run of this case at a magnitude [m/s²]."""
        from fapa.run import RunConfig
        from fapa.sim.push import make_push

        push = make_push(self.t_push, magnitude, self.direction, self.push_duration)
        return RunConfig(
            scene=self.scene,
            plant=self.plant,
            robot=self.robot,
            adapt=self.adapt,
            fapa_solver=self.fapa_solver,
            pushes=(push,),
            duration=self.stop_time,
            rrd=rrd,
            mpc_solver=cast("MpcSolver", self.mpc_solver),  # checked by _check_names
            replan=self.replan,
        )


def mode_label(adapt: str, replan: bool) -> str:
    """An adaptation mode as tables and plots name it: ``, no replan`` added when off."""
    return adapt if replan else f"{adapt}, no replan"


def _hash(key: Mapping[str, Any]) -> str:
    text = json.dumps(key, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def seed_offset(seed: int, jitter: float) -> float:
    """Push-time offset of a seed [s]: 0 for seed 0, else uniform in [−jitter, jitter]."""
    if seed == 0 or jitter == 0.0:
        return 0.0
    return float(np.random.default_rng(seed).uniform(-jitter, jitter))


def _check_names(spec: SweepSpec) -> tuple[dict[str, str], dict[str, Scene]]:
    """Check the backend, plants, robot, modes and scenes: (robot per plant, scene per name)."""
    from fapa.mpc import MPC_SOLVERS
    from fapa.run import RunConfig, check_config, resolve_robot
    from fapa.scene import load_scene

    name = spec.name
    if spec.mpc_solver not in MPC_SOLVERS:
        raise InputError(
            f"{name}: mpc_solver: unknown IS-MPC solver {spec.mpc_solver!r}; "
            f"available: {', '.join(MPC_SOLVERS)}"
        )
    robots: dict[str, str] = {}
    for i, plant in enumerate(spec.plants):
        try:
            check_config(RunConfig(plant=plant))
        except InputError as exc:
            raise InputError(f"{name}: plants[{i}]: {exc}") from exc
        try:
            robots[plant] = resolve_robot(RunConfig(plant=plant, robot=spec.robot)).name
        except InputError as exc:
            field_name = "robot" if spec.robot is not None else f"plants[{i}]"
            raise InputError(f"{name}: {field_name}: {exc}") from exc
    for i, mode in enumerate(spec.adapt):
        try:
            check_config(RunConfig(adapt=mode))
        except InputError as exc:
            raise InputError(f"{name}: adapt[{i}]: {exc}") from exc
    scenes = {}
    for i, s in enumerate(spec.scenes):
        try:
            scenes[s] = load_scene(s)
        except InputError as exc:
            raise InputError(f"{name}: scenes[{i}]: {exc}") from exc
    return robots, scenes


def _nominal_times(
    spec: SweepSpec, scene: str, plan: Plan
) -> list[tuple[float, float | None, str]]:
    """The push times before the seeds' offsets: (time [s], phase or None, field for messages).

    From phases: t = t_s^j + phase · (T_ds^j + T_ss^j) with j = ``phase_step``.
    """
    if spec.times is not None:
        return [(t, None, f"times[{i}]") for i, t in enumerate(spec.times)]
    assert spec.phases is not None and spec.phase_step is not None
    j = spec.phase_step
    if j >= len(plan.steps):
        raise InputError(
            f"{spec.name}: phase_step: scene {scene!r} has footsteps 1..{len(plan.steps) - 1}, "
            f"got {j}"
        )
    t0, dur = float(plan.start_times[j]), plan.steps[j].duration
    return [(t0 + p * dur, p, f"phases[{i}]") for i, p in enumerate(spec.phases)]


def _stop_time(
    spec: SweepSpec, scene: str, plan: Plan, t: float, where: str, by: str
) -> float | None:
    """When a run pushed at t [s] stops: ``settle`` after the push ends, None: the plan's end."""
    if t < 0.0:
        raise InputError(f"{spec.name}: {where}: the push starts before 0 s{by}")
    end = t + spec.push_duration
    if end >= plan.duration:
        raise InputError(
            f"{spec.name}: {where}: a push at {t:g} s does not end before the end of "
            f"scene {scene!r}'s plan ({plan.duration:g} s){by}"
        )
    if spec.settle is not None and end + spec.settle < plan.duration:
        from fapa.run import MIN_DURATION

        if end + spec.settle < MIN_DURATION:
            raise InputError(
                f"{spec.name}: {where}: the run would stop at {end + spec.settle:g} s, before "
                f"one control tick ({MIN_DURATION:g} s){by}; raise settle"
            )
        return end + spec.settle
    return None


def _replans(spec: SweepSpec, mode: str) -> tuple[bool, ...]:
    """The replanning values of a mode's cases: without adaptation nothing replans."""
    return spec.replan if mode != "none" else (True,)


def expand_cases(spec: SweepSpec) -> tuple[Case, ...]:
    """Every case of a spec, after checking it against the scenes and plants.

    Push times from phases use each scene's plan for the plant's robot.

    Raises:
        InputError: unknown scene, plant, robot, mode or IS-MPC solver, a
            footstep index a plan does not have, or a push that does not end
            before the end of a scene's plan (the message names the field).
    """
    from fapa.robot import load_robot

    robots, scenes = _check_names(spec)
    cases: list[Case] = []
    for s in spec.scenes:
        for plant in spec.plants:
            robot = robots[plant]
            try:
                _, plan = scenes[s].build(load_robot(robot))
            except FapaError as exc:
                raise InputError(f"{spec.name}: scene {s!r} for robot {robot!r}: {exc}") from exc
            for t_nom, phase, where in _nominal_times(spec, s, plan):
                for k, seed in enumerate(spec.seeds):
                    t = t_nom + seed_offset(seed, spec.jitter)
                    by = f" (seeds[{k}] = {seed} moves it to {t:g} s)" if t != t_nom else ""
                    stop = _stop_time(spec, s, plan, t, where, by)
                    cases += [
                        Case(
                            scene=s,
                            plant=plant,
                            robot=robot,
                            adapt=mode,
                            fapa_solver=spec.fapa_solver,
                            mpc_solver=spec.mpc_solver,
                            direction=d,
                            t_nominal=t_nom,
                            t_push=t,
                            phase=phase,
                            phase_step=spec.phase_step if phase is not None else None,
                            seed=seed,
                            push_duration=spec.push_duration,
                            stop_time=stop,
                            magnitudes=spec.magnitudes,
                            bisection=spec.bisection,
                            replan=replan,
                        )
                        for mode in spec.adapt
                        for replan in _replans(spec, mode)
                        for d in spec.directions
                    ]
    return tuple(cases)
