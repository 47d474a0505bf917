"""Exact primal–dual active-set solver of the IS-MPC axis QPs (bounds, one equality row).

The Hessian of IS-MPC is constant and tridiagonal (:func:`fapa.mpc.hessian`):
an iteration's equality-constrained subproblem is two tridiagonal solves per
axis, or, with few active bounds, a step in the range space of the
precomputed inverse. The iterations run as numba-compiled loops (the
problems are small, C × 3 with C ≈ 200: interpreted NumPy spent most of its
time in call overhead); the first use compiles them once and caches the
machine code beside the module.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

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
    _ldl: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False)
    _c: float = field(init=False, repr=False)
    _hinv: np.ndarray = field(init=False, repr=False)
    _ha: np.ndarray = field(init=False, repr=False)
    _aha: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.a = np.ascontiguousarray(self.a, dtype=float)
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
        d, lo, ok = _tri_factor(self._diag, self._off)
        if not ok:
            raise InputError("StructuredSolver: the Hessian is not positive definite")
        self._ldl = (d, lo)
        self._c = float(np.max(self._diag))
        # compile (or load the cached machine code) now, not inside a control tick
        n = len(self._diag)
        self.solve(np.zeros((n, 1)), np.zeros(1), -np.ones((n, 1)), np.ones((n, 1)))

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
        state = np.zeros(g.shape, dtype=np.int8) if active is None else active.astype(np.int8)
        d, lo = self._ldl
        found, x, state, iterations = _active_set(
            *(np.ascontiguousarray(v, dtype=float) for v in (g, b, lower, upper)),
            state,
            d,
            lo,
            self._diag,
            self._off,
            self._hinv,
            self._ha,
            self._aha,
            self.a,
            self._c,
            self.max_iter,
            self.tol,
            self.range_space_max,
        )
        return StructuredSolution(bool(found), x, state, int(iterations))


# -- the compiled iterations ---------------------------------------------------------


@njit(cache=True)
def _tri_factor(diag, off):
    """LDLᵀ of an SPD tridiagonal matrix: d (n,), l (n-1,); ok False if not PD."""
    n = diag.size
    d = np.empty(n)
    l = np.empty(max(n - 1, 0))
    d[0] = diag[0]
    if d[0] <= 0.0:
        return d, l, False
    for i in range(1, n):
        l[i - 1] = off[i - 1] / d[i - 1]
        d[i] = diag[i] - l[i - 1] * off[i - 1]
        if d[i] <= 0.0:
            return d, l, False
    return d, l, True


@njit(cache=True)
def _tri_solve(d, l, z):
    """Solve L D Lᵀ z = z in place, z (n, r)."""
    n, r = z.shape
    for i in range(1, n):
        for c in range(r):
            z[i, c] -= l[i - 1] * z[i - 1, c]
    for i in range(n):
        for c in range(r):
            z[i, c] /= d[i]
    for i in range(n - 2, -1, -1):
        for c in range(r):
            z[i, c] -= l[i] * z[i + 1, c]


@njit(cache=True)
def _dense_solve(kmat, rhs):
    """kmat⁻¹ rhs and True: Cholesky, or Gaussian elimination with partial pivoting
    when kmat is only semidefinite (dependent active constraints); False when singular."""
    n = rhs.size
    lo = np.zeros((n, n))
    chol = True
    for j in range(n):
        s = kmat[j, j]
        for p in range(j):
            s -= lo[j, p] * lo[j, p]
        if s <= 0.0:
            chol = False
            break
        lo[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = kmat[i, j]
            for p in range(j):
                s -= lo[i, p] * lo[j, p]
            lo[i, j] = s / lo[j, j]
    x = rhs.copy()
    if chol:
        for i in range(n):
            s = x[i]
            for p in range(i):
                s -= lo[i, p] * x[p]
            x[i] = s / lo[i, i]
        for i in range(n - 1, -1, -1):
            s = x[i]
            for p in range(i + 1, n):
                s -= lo[p, i] * x[p]
            x[i] = s / lo[i, i]
        return x, True
    a = kmat.copy()
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale = max(scale, abs(a[i, j]))
    for j in range(n):
        piv = j
        for i in range(j + 1, n):
            if abs(a[i, j]) > abs(a[piv, j]):
                piv = i
        if abs(a[piv, j]) <= 1e-14 * scale:
            return x, False
        if piv != j:
            for c in range(n):
                a[j, c], a[piv, c] = a[piv, c], a[j, c]
            x[j], x[piv] = x[piv], x[j]
        for i in range(j + 1, n):
            f = a[i, j] / a[j, j]
            if f != 0.0:
                for c in range(j, n):
                    a[i, c] -= f * a[j, c]
                x[i] -= f * x[j]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for c in range(i + 1, n):
            s -= a[i, c] * x[c]
        x[i] = s / a[i, i]
    return x, True


@njit(cache=True)
def _range_space_step(state, k, g, b, lower, upper, y, ay, hinv, ha, aha, x, lam):
    """The fixed-bounds step through the precomputed H⁻¹, for few active bounds.

    With y = H⁻¹ g, X = H⁻¹ (a νᵀ + Σ_r μ_r e_{i_r} e_{j_r}ᵀ) − y: one (m + k)-square
    system for the m multipliers ν of aᵀX = b and the k multipliers μ of the active
    bounds X[i_r, j_r] = l or u (``k``: their number; the Gram matrix of those
    constraints in the H⁻¹ metric). Writes the iterate ``x`` and the bound
    multipliers λ = −μ into ``lam``; False when that matrix is singular.
    """
    n, m = g.shape
    ii = np.empty(k, np.int64)
    jj = np.empty(k, np.int64)
    fixed = np.empty(k)
    r = 0
    for i in range(n):
        for j in range(m):
            s = state[i, j]
            if s != 0:
                ii[r] = i
                jj[r] = j
                fixed[r] = lower[i, j] if s < 0 else upper[i, j]
                r += 1
    size = m + k
    kmat = np.zeros((size, size))
    rhs = np.empty(size)
    for j in range(m):
        kmat[j, j] = aha
        rhs[j] = b[j] + ay[j]
    for r in range(k):
        h = ha[ii[r]]
        kmat[m + r, jj[r]] = h
        kmat[jj[r], m + r] = h
        rhs[m + r] = fixed[r] + y[ii[r], jj[r]]
        for s in range(k):
            if jj[s] == jj[r]:
                kmat[m + r, m + s] = hinv[ii[r], ii[s]]
    mu, ok = _dense_solve(kmat, rhs)
    if not ok:
        return False
    for i in range(n):
        for j in range(m):
            x[i, j] = ha[i] * mu[j] - y[i, j]
            lam[i, j] = 0.0
    for r in range(k):
        row = hinv[ii[r]]
        c = jj[r]
        w = mu[m + r]
        for i in range(n):
            x[i, c] += row[i] * w
        lam[ii[r], c] = -w
    return True


@njit(cache=True)
def _hmul_col(diag, off, x, j, out):
    """out = H x[:, j] for the tridiagonal H (diagonal ``diag``, off-diagonal ``off``)."""
    n = diag.size
    for i in range(n):
        v = diag[i] * x[i, j]
        if i + 1 < n:
            v += off[i] * x[i + 1, j]
        if i > 0:
            v += off[i - 1] * x[i - 1, j]
        out[i] = v


@njit(cache=True)
def _fixed_bounds_step(state, g, b, lower, upper, diag, off, a, x, lam):
    """Equality QP with the active bounds fixed, axis by axis, for many active bounds.

    The free variables' Hessian is a principal submatrix of H, tridiagonal (zero
    coupling between non-consecutive ones): one LDLᵀ solve with two right-hand
    sides (−g − H x_B and a) and the scalar ν of aᵀX = b. Writes the iterate
    ``x`` and the bound multipliers of H X + g − ν a + λ = 0 into ``lam``; False
    when the free block is not positive definite.
    """
    n, m = g.shape
    hx = np.empty(n)
    for j in range(m):
        for i in range(n):
            s = state[i, j]
            x[i, j] = lower[i, j] if s < 0 else (upper[i, j] if s > 0 else 0.0)
        _hmul_col(diag, off, x, j, hx)
        nf = 0
        for i in range(n):
            if state[i, j] == 0:
                nf += 1
        nu = 0.0
        if nf > 0:
            f = np.empty(nf, np.int64)
            c = 0
            for i in range(n):
                if state[i, j] == 0:
                    f[c] = i
                    c += 1
            fd = np.empty(nf)
            fo = np.empty(max(nf - 1, 0))
            z = np.empty((nf, 2))
            for c in range(nf):
                fd[c] = diag[f[c]]
                z[c, 0] = -g[f[c], j] - hx[f[c]]
                z[c, 1] = a[f[c]]
                if c + 1 < nf:
                    fo[c] = off[f[c]] if f[c + 1] == f[c] + 1 else 0.0
            d, l, ok = _tri_factor(fd, fo)
            if not ok:
                return False
            _tri_solve(d, l, z)
            denom = 0.0
            az0 = 0.0
            for c in range(nf):
                denom += a[f[c]] * z[c, 1]
                az0 += a[f[c]] * z[c, 0]
            if denom <= 0.0:
                return False
            ax = 0.0
            for i in range(n):
                ax += a[i] * x[i, j]
            nu = (b[j] - ax - az0) / denom
            for c in range(nf):
                x[f[c], j] = z[c, 0] + nu * z[c, 1]
        _hmul_col(diag, off, x, j, hx)
        for i in range(n):
            lam[i, j] = 0.0 if state[i, j] == 0 else -(hx[i] + g[i, j] - a[i] * nu)
    return True


@njit(cache=True)
def _active_set(
    g,
    b,
    lower,
    upper,
    state,
    hd,
    hl,
    diag,
    off,
    hinv,
    ha,
    aha,
    a,
    c,
    max_iter,
    tol,
    range_space_max,
):
    """Primal–dual active-set iterations from the active set ``state``.

    ``hd``, ``hl``: the LDLᵀ factors of H. Each iteration takes the fixed-bounds
    step of the active set, then the new active set: upper where
    λ + c (x − u) > 0, lower where λ + c (x − l) < 0. Returns (KKT verified, x,
    active set, iterations).
    """
    n, m = g.shape
    x = np.zeros((n, m))
    lam = np.zeros((n, m))
    y = np.empty((n, m))
    ay = np.zeros(m)
    have_y = False
    new = np.empty((n, m), np.int8)
    for it in range(1, max_iter + 1):
        k = 0
        for i in range(n):
            for j in range(m):
                if state[i, j] != 0:
                    k += 1
        if k <= range_space_max:
            if not have_y:
                y[:, :] = g
                _tri_solve(hd, hl, y)
                for j in range(m):
                    s = 0.0
                    for i in range(n):
                        s += a[i] * y[i, j]
                    ay[j] = s
                have_y = True
            ok = _range_space_step(state, k, g, b, lower, upper, y, ay, hinv, ha, aha, x, lam)
        else:
            ok = _fixed_bounds_step(state, g, b, lower, upper, diag, off, a, x, lam)
        if not ok:
            return False, x, state, it
        same = True
        for i in range(n):
            for j in range(m):
                v = 0
                if lam[i, j] + c * (x[i, j] - upper[i, j]) > 0.0:
                    v = 1
                if lam[i, j] + c * (x[i, j] - lower[i, j]) < 0.0:
                    v = -1
                new[i, j] = v
                if v != state[i, j]:
                    same = False
        if same:
            good = True
            for i in range(n):
                for j in range(m):
                    if x[i, j] < lower[i, j] - tol or x[i, j] > upper[i, j] + tol:
                        good = False
                    s = state[i, j]
                    if s > 0 and lam[i, j] < -tol:
                        good = False
                    if s < 0 and lam[i, j] > tol:
                        good = False
            return good, x, state, it
        state = new.copy()
    return False, x, state, max_iter
