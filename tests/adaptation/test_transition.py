"""The closed form of the transition weight G of eq. (9)."""

from __future__ import annotations

import numpy as np
import pytest

from fapa.adaptation import transition_weight
from fapa.mpc import stability_row


def test_the_closed_form_transition_weight_is_the_sampled_sum_of_eq_9(params):
    row = stability_row(params)
    p, dt = params.P, params.dt
    alpha = np.empty(p)
    alpha[:-1] = (row.s[:-1] - row.s[1:]) / dt  # w continued by the anticipative tail
    alpha[-1] = row.s[-1] / dt
    assert np.allclose(alpha[: params.C - 1], row.w[:-1])
    k = np.arange(1, p + 1) * dt
    rng = np.random.default_rng(0)
    offsets = np.concatenate([rng.uniform(-1.0, 4.5, 300), np.round(rng.uniform(-1, 4.5, 100), 2)])
    for u in offsets:
        T = rng.uniform(0.05, 0.8)
        direct = alpha @ np.clip((k - u) / T, 0.0, 1.0)
        assert transition_weight(u, T, params) == pytest.approx(direct, abs=1e-13)
        smooth = transition_weight(u, T, params, exact=False)
        assert abs(smooth - direct) < 4e-4  # the NLP's smooth form: close, checked exactly after
