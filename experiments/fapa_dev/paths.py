"""How often F-FAPA (default solver) takes each of its solve paths on random pushed states.

Usage: python experiments/fapa_dev/paths.py [cases per scene]
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).parent))
from fapa.adaptation import Fapa

from cases import MP, ROBOT, SCENES, kicked


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    rng = np.random.default_rng(2024)
    count: Counter[str] = Counter()
    for scene in SCENES:
        fapa = Fapa(ROBOT, SCENES[scene][0], MP, "f-fapa", "default")
        for _ in range(n):
            _, plan, t, st, _ = kicked(rng, scene)
            res = fapa.adapt(st, plan, plan, t)
            count["cases"] += 1
            count["found"] += res.found
            count["(21) tightened after the exact check"] += "tightened" in res.status
            count["ipopt fallback"] += "ipopt" in res.status
            count["retried with a larger elastic weight"] += (
                res.solves >= 2 and "tightened" not in res.status
            )
            count["rejected by the exact check"] += "rejected" in res.status
    for key, value in count.items():
        print(f"{key:40s} {value}")


if __name__ == "__main__":
    with threadpool_limits(limits=1, user_api="blas"):
        main()
