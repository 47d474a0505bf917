"""Exact primal–dual active-set solver of the IS-MPC axis QPs (bounds, one equality row).

The Hessian of IS-MPC is constant and tridiagonal (:func:`fapa.mpc.hessian`):
an iteration's equality-constrained subproblem is two tridiagonal solves per
axis, or, with few active bounds, a step in the range space of the
precomputed inverse.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg.lapack import dposv, dptsv

from fapa.errors import InputError


@dataclass(frozen=True, eq=False)
class StructuredSolution:
    """Solution of the axis QPs by :class:`StructuredSolver`.

    Attributes:
        found: the KKT conditions hold (primal bounds and multiplier signs).
        x: (C, m) predicted ZMP positions [m], one column per axis.
        active: (C, m) −1 at the lower bound, +1 at the upper, 0 free.
        iterations: active-set iterations.
    """

    found: bool
    x: np.ndarray
    active: np.ndarray
    iterations: int


@dataclass
class StructuredSolver:
    """Exact primal–dual active-set solver for the IS-MPC axis QPs.

    Solves, for every column j (axis), min ½ Xⱼᵀ H Xⱼ + gⱼᵀ Xⱼ subject to
    lⱼ ≤ Xⱼ ≤ uⱼ and aᵀ Xⱼ = bⱼ, with the constant tridiagonal H of IS-MPC,
    by the primal–dual active-set method (Hintermüller, Ito and Kunisch,
    2002). Each iteration fixes the bounds of the current active set and solves
    the equality-constrained QP of the free variables: their Hessian is a
    principal submatrix of a tridiagonal matrix, so two tridiagonal solves and
    one scalar multiplier per axis, O(C); with few active bounds the same step
    is cheaper in the range space of the precomputed H⁻¹. It stops when the active set
    repeats, which is exactly the KKT point (checked); the previous tick's
    active set, shifted by one sample, is the warm start. If it does not settle
    within ``max_iter`` iterations it reports ``found=False`` and the caller
    falls back to proxsuite.

    Attributes:
        H: (C, C) the tridiagonal Hessian (only its diagonals are used).
        a: (C,) the stability row.
    """

    H: np.ndarray
    a: np.ndarray
    max_iter: int = 30
    tol: float = 1e-9
    range_space_max: int = 48
    _diag: np.ndarray = field(init=False, repr=False)
    _off: np.ndarray = field(init=False, repr=False)
    _c: float = field(init=False, repr=False)
    _hinv: np.ndarray = field(init=False, repr=False)
    _ha: np.ndarray = field(init=False, repr=False)
    _aha: float = field(init=False, repr=False)
    _eye: tuple[np.ndarray, np.ndarray] | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        hinv = np.linalg.inv(self.H)
        self._hinv = np.ascontiguousarray(0.5 * (hinv + hinv.T))
        self._ha = self._hinv @ self.a
        self._aha = float(self.a @ self._ha)
        self._diag = np.diag(self.H).copy()
        self._off = np.diag(self.H, k=1).copy()
        if not np.allclose(
            self.H, np.diag(self._diag) + np.diag(self._off, 1) + np.diag(self._off, -1)
        ):
            raise InputError("StructuredSolver needs a tridiagonal Hessian")
        self._c = float(np.max(self._diag))

    def _eyes(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """The (m, m) identity and aᵀH⁻¹a times it (kept for the last m)."""
        if self._eye is None or len(self._eye[0]) != m:
            eye = np.eye(m)
            self._eye = (eye, self._aha * eye)
        return self._eye

    def _hsolve(self, g: np.ndarray) -> np.ndarray:
        """H⁻¹ g for (C, m) g: one tridiagonal solve, O(C), not the dense H⁻¹."""
        _, _, y, info = dptsv(self._diag, self._off, g)
        if info != 0:
            raise InputError("StructuredSolver: the Hessian is not positive definite")
        return np.asarray(y)

    def _hmul(self, x: np.ndarray) -> np.ndarray:
        """H @ x for (C, m) x, using the tridiagonal structure."""
        out = self._diag[:, None] * x
        out[:-1] += self._off[:, None] * x[1:]
        out[1:] += self._off[:, None] * x[:-1]
        return out

    def solve(
        self,
        g: np.ndarray,
        b: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        active: np.ndarray | None = None,
    ) -> StructuredSolution:
        """Solve the axis QPs (columns of g, lower, upper; entries of b).

        Args:
            g: (C, m) gradients.
            b: (m,) right-hand sides of aᵀ X = b.
            lower: (C, m) lower bounds.
            upper: (C, m) upper bounds.
            active: (C, m) warm-start active set (−1/0/+1), or None.
        """
        n, m = g.shape
        state = np.zeros((n, m), dtype=np.int8) if active is None else active.astype(np.int8)
        x = np.zeros((n, m))
        y: np.ndarray | None = None
        gap = np.empty((n, m))
        for it in range(1, self.max_iter + 1):
            flat = np.flatnonzero(state)  # the active bounds, row-major
            if flat.size <= self.range_space_max:
                if y is None:
                    y = self._hsolve(g)
                    ay = self.a @ y
                step = self._range_space(state, flat, g, b, lower, upper, y, ay)
            else:
                step = self._fixed_bounds_qp(state, g, b, lower, upper)
            if step is None:
                return StructuredSolution(False, x, state, it)
            x, lam = step
            new = np.zeros((n, m), dtype=np.int8)
            # λ + c (x − u) > 0 → upper, λ + c (x − l) < 0 → lower
            np.subtract(x, upper, out=gap)
            gap *= self._c
            gap += lam
            new[gap > 0.0] = 1
            np.subtract(x, lower, out=gap)
            gap *= self._c
            gap += lam
            new[gap < 0.0] = -1
            if (new == state).all():
                ok = bool(
                    (x >= lower - self.tol).all()
                    and (x <= upper + self.tol).all()
                    and (lam[state > 0] >= -self.tol).all()
                    and (lam[state < 0] <= self.tol).all()
                )
                return StructuredSolution(ok, x, state, it)
            state = new
        return StructuredSolution(False, x, state, self.max_iter)

    def _range_space(
        self,
        state: np.ndarray,
        flat: np.ndarray,
        g: np.ndarray,
        b: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        y: np.ndarray,
        ay: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """:meth:`_fixed_bounds_qp` through the precomputed H⁻¹, for few active bounds.

        One (k + m)-square system for k active bounds (``flat``: their indices
        in the row-major (C, m) arrays) and m axes.
        """
        n, m = g.shape
        ha = self._ha
        k = flat.size
        ii, jj = np.divmod(flat, m)
        eye_m, aha_eye = self._eyes(m)
        fixed = np.where(state.take(flat) < 0, lower.take(flat), upper.take(flat))
        same = jj[:, None] == jj[None, :]
        onehot = eye_m[jj]  # (k, m)
        rows = self._hinv.take(ii, axis=0)  # (k, C)
        kmat = np.empty((m + k, m + k))
        kmat[:m, :m] = aha_eye
        kmat[m:, :m] = ha.take(ii)[:, None] * onehot
        kmat[:m, m:] = kmat[m:, :m].T
        kmat[m:, m:] = rows.take(ii, axis=1) * same
        rhs = np.concatenate([b + ay, fixed + y.take(flat)])
        # the Gram matrix of the active constraints in the H⁻¹ metric: Cholesky,
        # LU when independent constraints are not (semidefinite)
        _, mu, info = dposv(kmat, rhs)
        if info != 0:
            try:
                mu = np.linalg.solve(kmat, rhs)
            except np.linalg.LinAlgError:
                return None
        x = ha[:, None] * mu[None, :m] - y
        if k:
            x += rows.T @ (onehot * mu[m:, None])
        # H X + g − ν a = Σ μ e: the bound multipliers are λ = −μ.
        lam = np.zeros((n, m))
        lam.put(flat, -mu[m:])
        return x, lam

    def _fixed_bounds_qp(
        self,
        state: np.ndarray,
        g: np.ndarray,
        b: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """Equality QP with the active bounds fixed: the iterate and the bound multipliers.

        Bound multipliers λ solve H X + g − ν a + λ = 0 (λ > 0 at an upper bound).
        """
        m = g.shape[1]
        x = np.where(state < 0, lower, np.where(state > 0, upper, 0.0))
        hx = self._hmul(x)  # H_{F,B} x_B on the free rows (x_F is 0 here)
        nus = np.zeros(m)
        for j in range(m):
            f = np.flatnonzero(state[:, j] == 0)
            if f.size == 0:
                continue  # fully fixed: the KKT check below decides
            rhs = np.stack([-g[f, j] - hx[f, j], self.a[f]], axis=1)
            if f.size == 1:
                z = rhs / self._diag[f[0]]
            else:
                # Consecutive free variables are coupled through the off-diagonal.
                off = np.where(np.diff(f) == 1, self._off[f[:-1]], 0.0)
                _, _, z, info = dptsv(self._diag[f], off, rhs)
                if info != 0:
                    return None
            af = self.a[f]
            denom = float(af @ z[:, 1])
            if denom <= 0.0:
                return None
            resid = b[j] - float(self.a @ x[:, j]) - float(af @ z[:, 0])
            nu = resid / denom
            x[f, j] = z[:, 0] + nu * z[:, 1]
            nus[j] = nu
        lam = -(self._hmul(x) + g - self.a[:, None] * nus[None, :])
        lam[state == 0] = 0.0
        return x, lam
