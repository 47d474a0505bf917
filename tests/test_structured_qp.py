import numpy as np
import proxsuite
import pytest

from fapa.errors import InputError
from fapa.mpc import MpcParams, hessian, stability_row
from fapa.structured_qp import StructuredSolver


@pytest.fixture(scope="module")
def qp(template):
    params = MpcParams.for_robot(template)
    row = stability_row(params)
    return hessian(params), row.w / np.linalg.norm(row.w)


def _proxsuite(h, a, g, b, lo, hi):
    qp = proxsuite.proxqp.dense.QP(len(g), 1, 0, True)
    qp.settings.eps_abs = 1e-10
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 1000
    qp.init(h, g, a[None, :], np.array([b]), None, None, None, lo, hi)
    qp.solve()
    assert qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    return np.array(qp.results.x)


def _objective(h, g, x):
    return 0.5 * x @ h @ x + g @ x


def _random_qp(rng, h, a, m, width, spread):
    """Random axis QPs: bounds of half-width ``width`` [m] around a random walk, the
    unconstrained optimum up to ``spread`` [m] away from it (a bump over a tenth of
    the horizon), and a right-hand side reachable inside the bounds."""
    n = len(a)
    centre = np.cumsum(rng.normal(0.0, 0.02, (n, m)), axis=0)
    lo, hi = centre - width, centre + width
    inside = rng.uniform(lo, hi)
    b = a @ inside
    bump = np.exp(-(((np.arange(n) - rng.uniform(0.2, 0.6) * n) / (0.05 * n)) ** 2))
    g = -h @ (centre + spread * bump[:, None])
    return g, b, lo, hi


@pytest.mark.parametrize(("width", "spread"), [(0.02, 0.04), (0.001, 0.05)])
def test_the_solution_is_the_qp_optimum_few_and_many_active_bounds(qp, width, spread):
    """Wide bounds exercise the range-space step, narrow ones the tridiagonal one."""
    h, a = qp
    solver = StructuredSolver(h, a)
    rng = np.random.default_rng(7)
    actives = []
    for _ in range(8):
        g, b, lo, hi = _random_qp(rng, h, a, 3, width, spread)
        sol = solver.solve(g, b, lo, hi)
        assert sol.found
        actives.append(np.count_nonzero(sol.active))
        for j in range(3):
            ref = _proxsuite(h, a, g[:, j], b[j], lo[:, j], hi[:, j])
            # proxsuite is iterative: 10 µm where the objective is flattest, and the
            # exact solver's objective no higher than proxsuite's
            np.testing.assert_allclose(sol.x[:, j], ref, atol=1e-5)
            assert _objective(h, g[:, j], sol.x[:, j]) <= _objective(h, g[:, j], ref) + 1e-12
        np.testing.assert_allclose(a @ sol.x, b, atol=1e-9)
        assert (sol.x >= lo - 1e-9).all() and (sol.x <= hi + 1e-9).all()
    if width < 0.01:
        assert min(actives) > solver.range_space_max  # the tridiagonal step
    else:
        assert 0 < max(actives) <= solver.range_space_max  # the range-space step


def test_a_warm_start_gives_the_same_solution_in_fewer_iterations(qp):
    h, a = qp
    solver = StructuredSolver(h, a)
    g, b, lo, hi = _random_qp(np.random.default_rng(2), h, a, 3, 0.01, 0.02)
    cold = solver.solve(g, b, lo, hi)
    warm = solver.solve(g, b, lo, hi, cold.active)
    assert cold.found and warm.found
    assert warm.iterations == 1 < cold.iterations
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-12)


def test_an_unreachable_equality_is_not_reported_found(qp):
    h, a = qp
    solver = StructuredSolver(h, a)
    n = len(a)
    lo, hi = -np.ones((n, 1)), np.ones((n, 1))
    b = np.array([2.0 * np.abs(a).sum()])  # aᵀX = b needs X beyond the bounds
    assert not solver.solve(np.zeros((n, 1)), b, lo, hi).found


def test_a_hessian_that_is_not_tridiagonal_is_refused(qp):
    h, a = qp
    dense = h.copy()
    dense[0, 2] = dense[2, 0] = 0.1
    with pytest.raises(InputError, match="tridiagonal"):
        StructuredSolver(dense, a)
