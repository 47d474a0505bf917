import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from fapa.model import LipModel, lip_flow


def test_discretization_matches_the_matrix_exponential_of_the_continuous_lip():
    eta, dt = 3.6, 0.01
    m = LipModel(eta, dt)
    # Continuous: d/dt (x, v, z) = F (x, v, z) + G u.
    f = np.array([[0, 1, 0], [eta**2, 0, -(eta**2)], [0, 0, 0]], dtype=float)
    g = np.array([0, 0, 1.0])
    big = np.zeros((4, 4))
    big[:3, :3], big[:3, 3] = f, g
    e = expm(big * dt)
    np.testing.assert_allclose(m.A, e[:3, :3], atol=1e-12)
    np.testing.assert_allclose(m.B, e[:3, 3], atol=1e-12)


def test_lip_flow_matches_numerical_integration_with_gravity_and_a_push():
    eta = 3.6
    state = np.array([[0.1, 0.3, 0.02], [-0.05, 0.1, 0.0], [0.8, -0.1, 0.01]])
    u = np.array([0.2, -0.4, 0.05])
    acc = np.array([3.0, -1.0, 0.5])

    def rhs(_t, y):
        c, v, z = y[0:3], y[3:6], y[6:9]
        return np.concatenate([v, eta**2 * (c - z) + np.array([0, 0, -9.81]) + acc, u])

    y0 = np.concatenate([state[:, 0], state[:, 1], state[:, 2]])
    sol = solve_ivp(rhs, (0, 0.37), y0, rtol=1e-11, atol=1e-12)
    out = lip_flow(eta, state, u, 0.37, acc)
    np.testing.assert_allclose(out[:, 0], sol.y[0:3, -1], atol=1e-8)
    np.testing.assert_allclose(out[:, 1], sol.y[3:6, -1], atol=1e-8)
    np.testing.assert_allclose(out[:, 2], sol.y[6:9, -1], atol=1e-10)


def test_the_com_rests_g_over_eta_squared_above_the_zmp():
    eta = 3.6
    h = 9.81 / eta**2
    state = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [h + 0.1, 0.0, 0.1]])
    out = lip_flow(eta, state, np.zeros(3), 2.0)
    np.testing.assert_allclose(out, state, atol=1e-12)
    assert math.isclose(LipModel(eta, 0.01).rest_height, h)
