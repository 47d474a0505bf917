"""IS-MPC (section IV of the paper) and its exact feasibility region (Prop. 1).

Per axis, in the frame of the current support foot, the decision variables are
the predicted ZMP positions X = (x_z^{k+1} … x_z^{k+C}); the ZMP velocities of
the paper are their differences, Ẋ_z = Z⁻¹ (X − z x_z^k). In these variables

* the ZMP constraints (3)–(7) are plain bounds X_mc ± d/2,
* the cost (10), ‖Ẋ_z‖² + β ‖X − X_mc‖², has a constant tridiagonal Hessian,
* the stability constraint (8) is one constant row, w·(X − z x_z^k) = x_u^k + b^k,
  with w = sᵀ Z⁻¹ > 0 (docs/ismpc.md),

so only the gradient, the bounds and one right-hand side change per tick. The
three axes are three small QPs, solved by an exact active-set method on this
structure (the default) or by proxsuite, each warm-started from its previous
solution. Because w > 0, the QP is feasible if and only if
w·(X^m − z x_z) ≤ x_u + b ≤ w·(X^M − z x_z) (eq. (9)): :func:`feasibility`.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any, Literal, get_args

import numpy as np
import proxsuite

from fapa.errors import InputError
from fapa.model import lip_flow
from fapa.plan import Plan, rotation
from fapa.robot import GRAVITY, PAPER_ZMP_BOX, RobotParams
from fapa.structured_qp import StructuredSolver

log = logging.getLogger(__name__)

AXES = ("x", "y", "z")


@dataclass(frozen=True)
class MpcParams:
    """IS-MPC parameters (the paper's values by default).

    Attributes:
        eta: LIP natural frequency η [1/s].
        dt: sampling interval δ [s].
        control_horizon: T_c [s].
        preview_horizon: T_p [s] (≥ T_c): the anticipative tail spans T_c..T_p.
        beta: weight β of the ZMP-to-box-centre cost.
        box: moving box size (d_x, d_y, d_z) [m].
        eps_abs: proxsuite absolute tolerance.
        max_iter: proxsuite iteration cap (an infeasible QP can otherwise run long).
    """

    eta: float = 3.6
    dt: float = 0.01
    control_horizon: float = 2.0
    preview_horizon: float = 4.0
    beta: float = 100.0
    box: tuple[float, float, float] = PAPER_ZMP_BOX
    eps_abs: float = 1e-7
    max_iter: int = 200

    @property
    def C(self) -> int:
        """Number of control samples."""
        return round(self.control_horizon / self.dt)

    @property
    def P(self) -> int:
        """Number of preview samples."""
        return round(self.preview_horizon / self.dt)

    @property
    def rest_height(self) -> float:
        """CoM height over the ZMP at rest, g / η² [m]."""
        return GRAVITY / self.eta**2

    @classmethod
    def for_robot(cls, robot: RobotParams, **overrides: object) -> MpcParams:
        """The paper's parameters with η from the robot's CoM height and its moving box."""
        values: dict[str, Any] = {"eta": robot.eta, "box": robot.zmp_box, **overrides}
        return cls(**values)


@dataclass(frozen=True)
class LipState:
    """State of the 3D LIP in the world frame.

    Attributes:
        com: CoM position (3,) [m].
        com_velocity: CoM velocity (3,) [m/s].
        zmp: ZMP position (3,) [m].
    """

    com: np.ndarray
    com_velocity: np.ndarray
    zmp: np.ndarray

    def as_matrix(self) -> np.ndarray:
        """(3, 3): rows x, y, z; columns CoM, CoM velocity, ZMP."""
        return np.stack([self.com, self.com_velocity, self.zmp], axis=1)

    @classmethod
    def from_matrix(cls, m: np.ndarray) -> LipState:
        """Inverse of :meth:`as_matrix`."""
        return cls(m[:, 0].copy(), m[:, 1].copy(), m[:, 2].copy())

    def capture_point(self, eta: float) -> np.ndarray:
        """p_c + ṗ_c / η (3,) [m]; z includes the rest height."""
        return self.com + self.com_velocity / eta

    def advanced(self, eta: float, zmp_velocity: np.ndarray, duration: float) -> LipState:
        """The state after ``duration`` [s] with a constant ZMP velocity [m/s]."""
        return LipState.from_matrix(lip_flow(eta, self.as_matrix(), zmp_velocity, duration))


@dataclass(frozen=True)
class Feasibility:
    """The feasibility region (9) at one tick, per axis in the support-foot frame.

    Attributes:
        lower: w·(X^m − z x_z) (3,) [m].
        upper: w·(X^M − z x_z) (3,) [m].
        value: x_u − x_z − tail, the quantity that must lie in [lower, upper] (3,) [m].
    """

    lower: np.ndarray
    upper: np.ndarray
    value: np.ndarray

    @property
    def margins(self) -> np.ndarray:
        """Distance (3,) [m] of the value inside its interval (negative outside)."""
        return np.minimum(self.value - self.lower, self.upper - self.value)

    @property
    def margin(self) -> float:
        """Smallest margin over the axes [m]."""
        return float(np.min(self.margins))

    def feasible(self, tol: float = 0.0) -> bool:
        """Whether eq. (9) holds on every axis (within ``tol`` [m])."""
        return self.margin >= -tol


@dataclass(frozen=True, eq=False)
class MpcProblem:
    """One tick's IS-MPC problem, per axis, in the support-foot frame.

    Attributes:
        t: time of the tick [s].
        origin: support-foot position (3,) [m]; the frame's origin.
        yaw: support-foot yaw [rad]; the frame's orientation.
        x0: (3, 3) state in the frame (z shifted by the rest height).
        centres: (P, 3) moving-box centres at t + δ … t + Pδ in the frame [m].
        lower: (C, 3) ZMP lower bounds [m].
        upper: (C, 3) ZMP upper bounds [m].
        gradient: (C, 3) linear cost terms.
        rhs: (3,) right-hand side of the stability constraint in X.
        feasibility: the feasibility region (9).
    """

    t: float
    origin: np.ndarray
    yaw: float
    x0: np.ndarray
    centres: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    gradient: np.ndarray
    rhs: np.ndarray
    feasibility: Feasibility

    def to_world(self, local: np.ndarray) -> np.ndarray:
        """Rotate a (…, 3) vector from the frame to the world (no translation)."""
        r = rotation(self.yaw)
        out = np.array(local, dtype=float, copy=True)
        out[..., :2] = local[..., :2] @ r.T
        return out

    def point_to_world(self, local: np.ndarray) -> np.ndarray:
        """Map (…, 3) points of the frame to the world (z rest shift not included)."""
        return self.to_world(local) + self.origin


@dataclass(frozen=True, eq=False)
class MpcResult:
    """Outcome of one IS-MPC solve.

    Attributes:
        found: all three axis QPs were solved exactly.
        status: per-axis solver status names.
        zmp_velocity: first ZMP velocity ṗ_z^k (3,) [m/s], world frame (zeros if not found).
        zmp_prediction: (C, 3) predicted ZMP [m], world frame.
        solve_time: wall time of the three solves [s].
        iterations: per-axis proxsuite iterations.
        feasibility: the feasibility region of the problem.
        relaxed: the QP was infeasible and the solution is the least-violation one
            (see :meth:`IsMpc.solve`), or a held ZMP if even that did not settle;
            ``found`` is then False.
    """

    found: bool
    status: tuple[str, ...]
    zmp_velocity: np.ndarray
    zmp_prediction: np.ndarray
    solve_time: float
    iterations: tuple[int, ...]
    feasibility: Feasibility
    relaxed: bool = False

    @property
    def usable(self) -> bool:
        """Whether the result carries a ZMP velocity to apply (exact or relaxed)."""
        return self.found or self.relaxed


@dataclass(frozen=True, eq=False)
class StabilityRow:
    """Constant vectors of the stability constraint.

    Attributes:
        s: (P,) s_i = λ^i (1 − λ) / η, weights of the ZMP velocities.
        w: (C,) w = sᵀ Z⁻¹ restricted to the control horizon (all > 0).
    """

    s: np.ndarray
    w: np.ndarray


def stability_row(params: MpcParams) -> StabilityRow:
    """The vectors s and w of the stability constraint (docs/ismpc.md) for these parameters."""
    lam = math.exp(-params.eta * params.dt)
    s = lam ** np.arange(params.P) * (1.0 - lam) / params.eta
    c = params.C
    w = np.empty(c)
    w[:-1] = (s[: c - 1] - s[1:c]) / params.dt
    w[-1] = s[c - 1] / params.dt
    return StabilityRow(s=s, w=w)


def frame_state(state: LipState, origin: np.ndarray, yaw: float, rest_height: float) -> np.ndarray:
    """The (3, 3) LIP state in a support-foot frame, z shifted by the rest height."""
    r = rotation(yaw)
    m = state.as_matrix()  # a new array
    m[:2, 0] = r.T @ (state.com[:2] - origin[:2])
    m[:2, 1] = r.T @ state.com_velocity[:2]
    m[:2, 2] = r.T @ (state.zmp[:2] - origin[:2])
    m[2, 0] = state.com[2] - origin[2] - rest_height
    m[2, 2] = state.zmp[2] - origin[2]
    return m


def feasibility_from(
    x0: np.ndarray, centres: np.ndarray, params: MpcParams, row: StabilityRow
) -> Feasibility:
    """Eq. (9) from a framed state (3, 3) and box centres (P, 3) in the same frame.

    This is the exact feasibility region: the IS-MPC QP has a solution if and
    only if ``value`` lies in [``lower``, ``upper``] on every axis.
    """
    c_len = params.C
    half = _half_box(tuple(params.box))
    xz = x0[:, 2]
    cu = x0[:, 0] + x0[:, 1] / params.eta  # capture point (z already shifted)
    tail_vel = (centres[c_len:, :] - centres[c_len - 1 : -1, :]) / params.dt  # i = C .. P-1
    tail = row.s[c_len:] @ tail_vel
    value = cu - xz - tail
    wsum = row.w @ (centres[:c_len, :] - xz[None, :])
    wtot = _weight_sum(row)
    return Feasibility(lower=wsum - wtot * half, upper=wsum + wtot * half, value=value)


@lru_cache(maxsize=8)
def _half_box(box: tuple[float, ...]) -> np.ndarray:
    """Half the moving box (3,) [m] (read-only, cached)."""
    out = 0.5 * np.asarray(box)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=8)
def _weight_sum(row: StabilityRow) -> float:
    """Σ w of a stability row (cached per row)."""
    return float(row.w.sum())


@lru_cache(maxsize=8)
def _offsets(dt: float, count: int) -> np.ndarray:
    """Sample offsets δ, 2δ … count·δ [s] (read-only, cached)."""
    out = dt * np.arange(1, count + 1)
    out.setflags(write=False)
    return out


def build_problem(
    state: LipState, plan: Plan, t: float, params: MpcParams, row: StabilityRow | None = None
) -> MpcProblem:
    """Build the IS-MPC problem of the tick at time t [s] from a world-frame state.

    The frame is the current support footstep's (position and yaw); the moving
    box centres come from the plan over the preview horizon.
    """
    row = row if row is not None else stability_row(params)
    support = plan.support_footstep(t)
    origin = support.position
    yaw = support.theta
    x0 = frame_state(state, origin, yaw, params.rest_height)
    world_c = plan.box_centres(t + _offsets(params.dt, params.P))
    r = rotation(yaw)
    centres = np.empty_like(world_c)
    centres[:, :2] = (world_c[:, :2] - origin[:2]) @ r
    centres[:, 2] = world_c[:, 2] - origin[2]
    feas = feasibility_from(x0, centres, params, row)
    c_len = params.C
    half = _half_box(tuple(params.box))
    ctrl = centres[:c_len, :]
    # Cost scaled by δ²/2: ½ Xᵀ (DᵀD + βδ² I) X + gᵀ X.
    gradient = -params.beta * params.dt**2 * ctrl
    gradient[0, :] -= x0[:, 2]
    rhs = feas.value + _weight_sum(row) * x0[:, 2]
    return MpcProblem(
        t=t,
        origin=origin,
        yaw=yaw,
        x0=x0,
        centres=centres,
        lower=ctrl - half,
        upper=ctrl + half,
        gradient=gradient,
        rhs=rhs,
        feasibility=feas,
    )


def relaxed_problem(problem: MpcProblem, row: StabilityRow) -> MpcProblem:
    """The problem with the stability constraint's right-hand side clipped into (9).

    (8) reads w·X = rhs with the ZMP bounds X^m ≤ X ≤ X^M and w > 0, so the
    values of w·X that the bounds allow are [w·X^m, w·X^M]; clipping rhs into
    that interval (0.1 mm inside: at its very end every bound is active and
    the QP degenerates) gives the feasible problem closest to the original in
    the violation of (8).
    """
    lo = row.w @ problem.lower
    hi = row.w @ problem.upper
    inset = np.minimum(1e-4, 0.25 * (hi - lo))
    rhs = np.clip(problem.rhs, lo + inset, hi - inset)
    f = problem.feasibility
    return replace(problem, rhs=rhs, feasibility=replace(f, value=f.value + (rhs - problem.rhs)))


def hessian(params: MpcParams) -> np.ndarray:
    """The constant (C, C) Hessian DᵀD + βδ² I of one axis (tridiagonal)."""
    c_len = params.C
    h = np.diag(np.full(c_len, 2.0)) - np.eye(c_len, k=1) - np.eye(c_len, k=-1)
    h[-1, -1] = 1.0
    return h + params.beta * params.dt**2 * np.eye(c_len)


@dataclass
class _AxisSolver:
    qp: proxsuite.proxqp.dense.QP
    initialized: bool = False


MpcSolver = Literal["structured", "proxsuite"]
MPC_SOLVERS: tuple[str, ...] = get_args(MpcSolver)
"""IS-MPC QP solvers: the exact structured active-set solver (default, with
proxsuite as its fallback) or proxsuite alone."""


@dataclass
class IsMpc:
    """The IS-MPC solver: three QPs, one per axis, warm-started tick to tick.

    Build a problem with :func:`build_problem` (or :meth:`build`) and solve it
    with :meth:`solve`; the solver keeps only the warm-start state.

    Attributes:
        params: the IS-MPC parameters.
        solver: ``"structured"`` (exact active-set solver exploiting the
            constant tridiagonal Hessian; proxsuite when it does not settle) or
            ``"proxsuite"`` (proxsuite dense with box constraints only).
    """

    params: MpcParams
    solver: MpcSolver = "structured"
    row: StabilityRow = field(init=False)
    fallbacks: int = field(init=False, default=0)
    _axes: list[_AxisSolver] = field(init=False, repr=False)
    _H: np.ndarray = field(init=False, repr=False)
    _a: np.ndarray = field(init=False, repr=False)
    _a_scale: float = field(init=False, repr=False)
    _structured: StructuredSolver = field(init=False, repr=False)
    _active: np.ndarray | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        if self.solver not in MPC_SOLVERS:
            raise InputError(
                f"unknown IS-MPC solver {self.solver!r}; available: {', '.join(MPC_SOLVERS)}"
            )
        self.row = stability_row(self.params)
        self._H = hessian(self.params)
        self._a_scale = 1.0 / float(np.linalg.norm(self.row.w))
        self._a = (self.row.w * self._a_scale)[None, :]
        self._structured = StructuredSolver(self._H, self._a[0])
        self._axes = []
        for _ in AXES:
            qp = proxsuite.proxqp.dense.QP(self.params.C, 1, 0, True)
            qp.settings.eps_abs = self.params.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = self.params.max_iter
            qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            qp.settings.verbose = False
            self._axes.append(_AxisSolver(qp))

    def build(self, state: LipState, plan: Plan, t: float) -> MpcProblem:
        """:func:`build_problem` with this solver's parameters and constant rows."""
        return build_problem(state, plan, t, self.params, self.row)

    def reset(self) -> None:
        """Forget the warm start (e.g. after a discontinuity)."""
        for ax in self._axes:
            ax.initialized = False
        self._active = None

    def _solve_proxsuite(self, i: int, problem: MpcProblem) -> tuple[str, int, np.ndarray | None]:
        ax = self._axes[i]
        g = problem.gradient[:, i]
        b = np.array([problem.rhs[i] * self._a_scale])
        lo, hi = problem.lower[:, i], problem.upper[:, i]
        qp = ax.qp
        warm = ax.initialized
        if warm:
            qp.update(g=g, b=b, l_box=lo, u_box=hi, update_preconditioner=False)
        else:
            qp.init(self._H, g, self._a, b, None, None, None, lo, hi)
            ax.initialized = True
        qp.solve()
        iters = int(qp.results.info.iter)
        if warm and qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            # A warm start far from the new problem can mislead proxsuite's
            # infeasibility detection: confirm from a cold start.
            qp.init(self._H, g, self._a, b, None, None, None, lo, hi)
            qp.solve()
            iters += int(qp.results.info.iter)
        st = qp.results.info.status
        if st != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            ax.initialized = False  # the next solve starts afresh
            return st.name, iters, None
        return "SOLVED", iters, np.array(qp.results.x)

    def solve(self, problem: MpcProblem, relax: bool = False) -> MpcResult:
        """Solve the three axis QPs of ``problem``; never raises on solver failure.

        With the structured solver an axis whose state lies outside the exact
        feasibility region (9) is reported infeasible without a solve. With
        ``relax``, an infeasible problem is solved again with the stability
        constraint (8) moved to the nearest value that the ZMP bounds allow
        (:func:`relaxed_problem`): the least violation of (8) with the ZMP
        kept inside its bounds, returned with ``relaxed`` set.
        """
        result = self._solve(problem)
        if result.found or not relax:
            return result
        again = self._solve(relaxed_problem(problem, self.row))
        if not again.found:
            # not even the relaxed QP settled (a degenerate vertex): hold the ZMP
            log.debug("relaxed IS-MPC QP not solved at t=%.3f; the ZMP is held", problem.t)
            again = replace(again, zmp_velocity=np.zeros(3))
        return replace(
            again,
            found=False,
            relaxed=True,
            status=result.status,
            solve_time=result.solve_time + again.solve_time,
            feasibility=problem.feasibility,
        )

    def _solve(self, problem: MpcProblem) -> MpcResult:
        t0 = time.perf_counter()
        statuses: list[str] = []
        iters: list[int] = []
        xs = np.zeros((self.params.C, 3))
        found = True
        if self.solver == "structured":
            margins = problem.feasibility.margins
            if (margins < -1e-9).any():
                # Eq. (9) is exact: no solve can succeed.
                statuses = ["INFEASIBLE" if mg < -1e-9 else "NOT_SOLVED" for mg in margins]
                iters = [0, 0, 0]
                self._active = None
                found = False
            else:
                warm = None
                if self._active is not None:
                    warm = np.zeros_like(self._active)
                    warm[:-1] = self._active[1:]  # the horizon moved one sample forward
                sol = self._structured.solve(
                    problem.gradient,
                    problem.rhs * self._a_scale,
                    problem.lower,
                    problem.upper,
                    warm,
                )
                if sol.found:
                    self._active = sol.active
                    xs = sol.x
                    statuses = ["SOLVED"] * 3
                    iters = [sol.iterations] * 3
                else:
                    self._active = None
                    self.fallbacks += 1
                    log.debug("structured IS-MPC solver did not settle; using proxsuite")
        if self.solver == "proxsuite" or (found and not statuses):
            for i in range(len(AXES)):
                status, it, x = self._solve_proxsuite(i, problem)
                statuses.append(status)
                iters.append(it)
                if x is None:
                    found = False
                else:
                    xs[:, i] = x
        solve_time = time.perf_counter() - t0
        if found:
            u_local = (xs[0, :] - problem.x0[:, 2]) / self.params.dt
            velocity = problem.to_world(u_local)
            prediction = problem.point_to_world(xs)
        else:
            velocity = np.zeros(3)
            prediction = np.full((self.params.C, 3), np.nan)
            log.debug("IS-MPC not solved at t=%.3f: %s", problem.t, statuses)
        return MpcResult(
            found=found,
            status=tuple(statuses),
            zmp_velocity=velocity,
            zmp_prediction=prediction,
            solve_time=solve_time,
            iterations=tuple(iters),
            feasibility=problem.feasibility,
        )
