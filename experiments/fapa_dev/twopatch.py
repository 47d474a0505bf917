"""Two-patches scene (Figs. 6-7): backward pushes around t = 4.5 s, F-FAPA vs V-FAPA.

Prints, per push time, direction and velocity change, whether each mode finds
a plan, the patches of footsteps l+1 .. l+F and where footstep 5 goes.

Usage: python experiments/fapa_dev/twopatch.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from fapa.adaptation import Fapa
from fapa.mpc import LipState

from cases import MP, ROBOT, SCENES, nominal


def main() -> None:
    world, plan = SCENES["two-patches"]
    traj = nominal("two-patches")
    ff = Fapa(ROBOT, world, MP, "f-fapa")
    vf = Fapa(ROBOT, world, MP, "v-fapa")
    directions = {
        "(-2,-1)": np.array([-2.0, -1.0, 0.0]) / np.sqrt(5.0),
        "(-1,0)": np.array([-1.0, 0.0, 0.0]),
    }
    for t_push in (4.3, 4.5, 4.7):
        t, st = traj[round(t_push / MP.dt)]
        print(f"t = {t:.2f} s, {plan.phase_at(t)}")
        for mag in (0.05, 0.08, 0.1, 0.12, 0.15, 0.2, 0.25, 0.3):
            for name, d in directions.items():
                pushed = LipState(st.com.copy(), st.com_velocity + mag * d, st.zmp.copy())
                f = ff.adapt(pushed, plan, plan, t)
                v = vf.adapt(pushed, plan, plan, t)
                five = ""
                if v.found and v.l <= 5 < v.l + len(v.subplan):
                    s5 = v.subplan[5 - v.l]
                    five = f" footstep 5 at x={s5.x:.3f} z={s5.z:.2f}"
                print(
                    f"  {name:8s} |dv|={mag:.2f} m/s: F-FAPA {'found' if f.found else 'none ':5s}"
                    f" | V-FAPA {'found' if v.found else 'none ':5s} patches {v.patches}"
                    f" cost {v.cost:.4g}{five}"
                )


if __name__ == "__main__":
    main()
