"""Why F-FAPA finds no plan on random pushed states: an independent multi-start check.

For every state where the default F-FAPA reports no plan, ipopt solves the same
NLP with the elastic slacks fixed to zero (the hard constraints (12)-(21)) from
the current plan and from random starts within 0.2 of it; a success would be a
plan F-FAPA missed. Otherwise the least violation over the starts is reported.
(Uses the module's internals: a development check, not an API.)

Usage: python experiments/fapa_dev/failures.py [cases per scene] [starts]
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).parent))
from fapa.adaptation import Fapa, FapaProblem

from cases import MP, ROBOT, SCENES, kicked


def multistart(fapa: Fapa, prob: FapaProblem, rng: np.random.Generator, starts: int) -> float:
    """0 if some start solves the hard NLP, else the least elastic violation found [m]."""
    nlp = fapa._nlp(prob.n, prob.tail, False)
    ipopt = fapa._solver(nlp, "ipopt")
    values = dict(prob.values)
    values["rho"] = np.array([fapa.params.elastic_weight])
    values["known"] = prob.x0
    p = nlp.symbols.pack(values)
    free = nlp.free
    lbg, ubg, slack0 = fapa._feasibility_rows(nlp, prob.x0[free], p, np.zeros(3))
    ne = slack0.size
    lo, hi = prob.lbx[free], prob.ubx[free]
    best = np.inf
    for k in range(starts):
        x0 = prob.x0[free].copy()
        if k:
            x0 = rng.uniform(np.maximum(lo, x0 - 0.2), np.minimum(hi, x0 + 0.2))
        lbx = np.concatenate([lo, np.zeros(ne)])
        for ub_slack in (0.0, np.inf):  # hard, then elastic
            ubx = np.concatenate([hi, np.full(ne, ub_slack)])
            sol = ipopt(
                x0=np.concatenate([x0, np.zeros(ne)]), p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg
            )
            if ub_slack == 0.0 and ipopt.stats()["success"]:
                return 0.0
            if ub_slack > 0.0:
                best = min(best, float(np.max(np.asarray(sol["x"]).ravel()[-ne:])))
    return best


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 60
    starts = int(sys.argv[2]) if len(sys.argv) > 2 else 8
    rng = np.random.default_rng(2024)
    count: Counter[str] = Counter()
    least: list[float] = []
    for scene in SCENES:
        fapa = Fapa(ROBOT, SCENES[scene][0], MP, "f-fapa", "default")
        for _ in range(n):
            _, plan, t, st, _ = kicked(rng, scene)
            res = fapa.adapt(st, plan, plan, t)
            if res.found:
                count["found"] += 1
                continue
            v = multistart(fapa, fapa.build(st, plan, plan, t), rng, starts)
            if v == 0.0:
                count["missed: the hard NLP has a solution"] += 1
                print(f"missed: {scene} t={t:.2f} {res.status}")
            else:
                count["not found, no start solves the hard NLP"] += 1
                least.append(v)
    for key, value in count.items():
        print(f"{key:42s} {value}")
    if least:
        print(
            f"least violation over the starts: min {min(least):.4f} m, median {np.median(least):.4f} m"
        )


if __name__ == "__main__":
    with threadpool_limits(limits=1, user_api="blas"):
        main()
