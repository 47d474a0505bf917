"""The whole-body IK's QP: tasks set each tick, mink's objective, the joint limits as bounds.

``min ½ Δqᵀ H Δq + cᵀ Δq`` subject to ``lower ≤ Δq ≤ upper``: mink's
objective of weighted task residuals and mink's joint position and velocity
limits, solved by DAQP with the limits as its simple bounds (other solvers
through qpsolvers).
"""

from __future__ import annotations

from ctypes import c_int
from functools import lru_cache

import daqp
import mink
import mujoco
import numpy as np
import qpsolvers

from fapa.errors import InputError, SolverError


class LinearTask(mink.Task):
    """A task whose Jacobian and wanted displacement are set from outside each tick.

    mink minimises ``‖cost · (J Δq + gain · e)‖²``; with ``gain = 1`` and
    ``e = −Δx*`` that is ``‖cost · (J Δq − Δx*)‖²``.
    """

    def __init__(self, cost: np.ndarray) -> None:
        super().__init__(cost=np.asarray(cost, dtype=float).copy(), gain=1.0)
        self._jac = np.zeros((len(self.cost), 0))
        self._err = np.zeros(len(self.cost))

    def set(self, jacobian: np.ndarray, displacement: np.ndarray, cost: np.ndarray) -> None:
        self._jac = jacobian
        self._err = -displacement
        self.cost = cost

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return self._err

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        return self._jac


class PostureTask(mink.PostureTask):
    """mink's posture task, its constant Jacobian (identity, free joint zeroed) built once."""

    _jac: np.ndarray | None = None

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        if self._jac is None:
            jac = super().compute_jacobian(configuration)
            jac.setflags(write=False)
            self._jac = jac
        return self._jac


def objective(
    conf: mink.Configuration, tasks: list[mink.Task], damping: float
) -> tuple[np.ndarray, np.ndarray]:
    """mink's IK objective (H, c) of tasks with weighted residuals, in mink's arithmetic.

    ``½ Δqᵀ H Δq + cᵀ Δq`` with ``H = WᵀW + (damping + Σ μ) I`` and
    ``c = −eᵀW`` for the stacked weighted Jacobians W and errors e.
    """
    jacobians, errors, mu = [], [], 0.0
    for task in tasks:
        weighted_jacobian, weighted_error, task_mu = task.compute_qp_residual(conf)
        jacobians.append(weighted_jacobian)
        errors.append(weighted_error)
        mu += task_mu
    W = np.vstack(jacobians)
    H = W.T @ W
    c = -(np.concatenate(errors) @ W)
    H.flat[:: len(c) + 1] += damping + mu
    return H, c


@lru_cache(maxsize=32)
def weights(n: int, weight: float) -> np.ndarray:
    """A task's cost vector: ``n`` times ``weight`` (read-only, shared)."""
    out = np.full(n, weight)
    out.setflags(write=False)
    return out


class JointLimits:
    """mink's joint position and velocity limits as bounds ``lower ≤ Δq ≤ upper``.

    :class:`mink.ConfigurationLimit` (``gain``) and :class:`mink.VelocityLimit`
    (``vmax`` by joint name) are rows of a selection matrix, ``±Δq_i ≤ h``: the
    same set as the box intersecting them, in mink's arithmetic for each bound.
    The free joint's coordinates are unbounded (±1e30, DAQP's infinity).
    """

    INF = 1e30

    def __init__(self, model: mujoco.MjModel, gain: float, vmax: dict[str, float]) -> None:
        position = mink.ConfigurationLimit(model, gain=gain)
        velocity = mink.VelocityLimit(model, vmax)
        if len(position._ball_qposadr) or position.projection_matrix is None:
            raise InputError("the whole-body IK handles hinge and slide joint limits only")
        self.model, self.gain = model, gain
        self.lower, self.upper, self.indices = position.lower, position.upper, position.indices
        self._velocity = (np.asarray(velocity.indices, dtype=int), np.asarray(velocity.limit))
        self._dmax = np.empty(model.nv)
        self._dmin = np.empty(model.nv)

    def bounds(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) bounds (nv,) on Δq at configuration ``q`` for a step of ``dt`` [s]."""
        mujoco.mj_differentiatePos(self.model, self._dmax, 1.0, q, self.upper)
        mujoco.mj_differentiatePos(self.model, self._dmin, 1.0, self.lower, q)
        nv = self.model.nv
        lower, upper = np.full(nv, -self.INF), np.full(nv, self.INF)
        lower[self.indices] = -(self.gain * self._dmin[self.indices])
        upper[self.indices] = self.gain * self._dmax[self.indices]
        vi, limit = self._velocity
        if vi.size:
            v = dt * limit
            lower[vi] = np.maximum(lower[vi], -v)
            upper[vi] = np.minimum(upper[vi], v)
        return lower, upper


def solve_qp(
    H: np.ndarray, c: np.ndarray, lower: np.ndarray, upper: np.ndarray, solver: str
) -> np.ndarray:
    """Δq minimising ``½ Δqᵀ H Δq + cᵀ Δq`` within the bounds.

    Raises:
        SolverError: the solver found no solution.
    """
    if solver == "daqp":
        # DAQP takes bounds on every variable as its first constraints (no rows of A)
        sense = np.zeros(lower.size, dtype=c_int)
        x, _, exitflag, _ = daqp.solve(H, c, np.zeros((0, len(c))), upper, lower, sense)
        found = exitflag > 0
    else:
        result = qpsolvers.solve_problem(qpsolvers.Problem(H, c, lb=lower, ub=upper), solver=solver)
        found, x = result.found, result.x
    if not found or x is None:
        raise SolverError(f"whole-body IK: {solver} found no solution")
    return np.asarray(x)
