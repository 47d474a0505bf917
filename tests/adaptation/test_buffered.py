"""A CasADi function called through its buffer gives what the ordinary call gives."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from fapa.adaptation.buffered import Buffered


def _nlp():
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    problem = {"x": x, "p": p, "f": ca.sumsqr(x - p), "g": x[0] * x[1]}
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"}
    return ca.nlpsol("s", "ipopt", problem, opts)


def test_a_buffered_solver_gives_the_ordinary_calls_solution_and_statistics():
    plain, buffered = _nlp(), Buffered(_nlp())
    for target, lo in (([2.0, 1.0], 3.0), ([0.5, 0.5], 1.0), ([1.0, -1.0], -np.inf)):
        args = dict(x0=np.array([1.0, 1.0]), p=np.array(target), lbg=np.array([lo]))
        ref = plain(**args)
        got = buffered(**args)  # ubg, lbx, ubx, multipliers at their defaults
        assert np.allclose(got["x"], np.asarray(ref["x"]).ravel(), atol=1e-12)
        assert got["f"][0] == pytest.approx(float(ref["f"]), abs=1e-12)
        assert buffered.stats()["iter_count"] == plain.stats()["iter_count"]
        assert buffered.stats()["return_status"] == plain.stats()["return_status"]


def test_a_buffered_function_returns_copies_and_refuses_unknown_arguments():
    x = ca.SX.sym("x", 3)
    f = Buffered(ca.Function("f", [x], [2 * x], ["x"], ["y"]))
    a = f.call(np.array([1.0, 2.0, 3.0]))[0]
    b = f.call(np.array([0.0, 0.0, 1.0]))[0]
    assert a.tolist() == [2.0, 4.0, 6.0] and b.tolist() == [0.0, 0.0, 2.0]
    assert f(x=np.ones(3))["y"].tolist() == [2.0, 2.0, 2.0]
    with pytest.raises(KeyError, match="valid"):
        f(z=np.ones(3))
