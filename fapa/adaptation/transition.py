"""The weight G of one moving-box transition in eq. (9), in closed form.

The moving-box centre enters (9) only through exponentially weighted sums of
its samples at t_k + iδ, i = 1..P. With the weights of (9) — the vector w of
the control horizon continued by the anticipative tail — every transition of
the box from anchor j − 1 to anchor j contributes (a_j − a_{j−1}) G(t_s^j − t_k,
T_ds^j), where

    G(u, T) = Σ_{i=1}^{P} α_i clip((iδ − u)/T, 0, 1),
    α_i = λ^{i−1} (1 − λ)² / (ηδ) (i < P),  α_P = λ^{P−1} (1 − λ) / (ηδ),

λ = e^{−ηδ}. Each clipped ramp is the difference of two ramps, and
Σ α_i max(iδ − v, 0) is a geometric sum over the samples after v, the first of
which is ⌊v/δ⌋ + 1: a cost independent of P. That sampled form is piecewise
linear in the timings, with a kink whenever a transition boundary crosses a
sample time, and the NLP solvers stall on those kinks; the NLP therefore uses
the same closed form with the unrounded index v/δ, which is smooth, equal to the
sampled sum when v is a multiple of δ and within 4.5e-5 s of it in between.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fapa.mpc import MpcParams


@dataclass(frozen=True)
class SumWeights:
    """Constants of the exponentially weighted sums of eq. (9)."""

    dt: float
    samples: int  # P
    lam: float
    b: float  # (1 − λ)² / (ηδ)
    q_p: float  # Q(P)
    tail: float  # P λ^{P−1} / (1 − λ)
    total: float  # Σ α = Σ w = s_0 / δ
    eta_dt: float

    @classmethod
    def of(cls, params: MpcParams) -> SumWeights:
        lam = math.exp(-params.eta * params.dt)
        p = params.P
        q_p = lam ** (p - 1) * (p * (1.0 - lam) + lam) / (1.0 - lam) ** 2
        return cls(
            dt=params.dt,
            samples=p,
            lam=lam,
            b=(1.0 - lam) ** 2 / (params.eta * params.dt),
            q_p=q_p,
            tail=p * lam ** (p - 1) / (1.0 - lam),
            total=(1.0 - lam) / (params.eta * params.dt),
            eta_dt=params.eta * params.dt,
        )


def ramp_sum(v: Any, k: SumWeights, ops: Any, exact: bool = True) -> Any:
    """Σ_{i=1}^{P} α_i max(iδ − v, 0), in closed form (numpy or casadi ``ops``).

    With ``exact`` the first sample after v is ⌊v/δ⌋ + 1 and the value is the
    sampled sum; without, the sample index v/δ is not rounded: the result is
    smooth in v, equal to the sampled sum when v is a multiple of δ, and the
    sampled sum is its linear interpolant in between (it lies above, by at
    most 4.5e-5 s for the paper's parameters, decaying as e^{−ηv}).
    """
    lam = k.lam
    vv = ops.fmin(v, k.samples * k.dt)
    index = ops.floor(vv / k.dt) if exact else vv / k.dt
    m = ops.fmin(ops.fmax(index, 0.0), k.samples - 1)
    lam_m = ops.exp(-k.eta_dt * m)
    s0 = k.b * lam_m / (1.0 - lam)  # Σ_{i>m} α_i
    q_m1 = lam_m * ((m + 1.0) * (1.0 - lam) + lam) / (1.0 - lam) ** 2
    s1 = k.b * (q_m1 - k.q_p + k.tail)  # Σ_{i>m} i α_i
    return k.dt * s1 - vv * s0


def transition(u: Any, duration: Any, k: SumWeights, ops: Any, exact: bool = True) -> Any:
    """G(u, T) with numpy or casadi ``ops`` (see :func:`ramp_sum` for ``exact``)."""
    return (ramp_sum(u, k, ops, exact) - ramp_sum(u + duration, k, ops, exact)) / duration


def transition_weight(
    offset: float, duration: float, params: MpcParams, exact: bool = True
) -> float:
    """G(u, T): weight of one moving-box transition in the feasibility condition (9).

    G = Σ_{i=1}^{P} α_i clip((iδ − u)/T, 0, 1) with the weights α of the
    module docstring, i.e. the exponentially weighted sum (control horizon and
    anticipative tail) of the sampled sigmoid of a transition starting u after
    the current time and lasting T. Evaluated in closed form.

    Args:
        offset: u, start of the transition relative to the current time [s].
        duration: T, its duration (the double support) [s], > 0.
        params: the IS-MPC parameters.
        exact: the sampled sum (default); else its smooth interpolation in the
            timings, which the NLP uses (see the module docstring).
    """
    return float(transition(offset, duration, SumWeights.of(params), np, exact))
