"""Time split per 10 ms control tick (IK, physics) and real-time factor of the full-body loop.

Usage: python experiments/talos_dev/bench.py [timestep]
"""

from __future__ import annotations

import copy
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from fapa.kinematics import SoleReference, WholeBodyReference
from fapa.robot import load_robot
from fapa.sim import mjcf
from fapa.sim.fullbody import FullBodyPlant

from walkref import ScriptedWalk, Step


def main() -> None:
    robot = load_robot("talos")
    if len(sys.argv) > 1:
        extra = copy.deepcopy(robot.extra)
        extra["model"]["timestep"] = float(sys.argv[1])
        robot = dataclasses.replace(robot, extra=extra)
    t = time.perf_counter()
    mjcf.build_model(robot)
    build = time.perf_counter() - t
    left0, right0 = np.array([0.0, 0.1, 0.0]), np.array([0.0, -0.1, 0.0])
    t = time.perf_counter()
    plant = FullBodyPlant(robot, SoleReference(left0), SoleReference(right0))
    setup = time.perf_counter() - t
    print(
        f"model build {build * 1e3:.0f} ms, plant setup (build + initial IK) {setup * 1e3:.0f} ms"
    )
    c0, _ = plant.measured_com()
    ref = WholeBodyReference(c0, np.zeros(3), SoleReference(left0), SoleReference(right0))
    for _ in range(200):
        plant.step(ref)
    tm = plant.timing()
    print(
        f"stand  dt {plant.timestep * 1e3:.1f} ms: IK {tm.ik / tm.ticks * 1e3:.3f} ms, "
        f"physics {tm.physics / tm.ticks * 1e3:.3f} ms, measurement "
        f"{tm.measurement / tm.ticks * 1e3:.3f} ms per tick, RTF {tm.real_time_factor:.1f}"
    )
    steps, x = [], 0.0
    for i in range(6):
        side = "right" if i % 2 == 0 else "left"
        x += 0.15 if i < 5 else 0.0
        steps.append(Step(side, np.array([x, -0.1 if side == "right" else 0.1, 0.0])))
    plant = FullBodyPlant(robot, SoleReference(left0), SoleReference(right0))
    walk = ScriptedWalk(left0, right0, steps, plant.measured_com()[0], robot.com_height)
    wall = time.perf_counter()
    while plant.time < walk.T - 1e-9:
        plant.step(walk.reference(plant.time))
        if plant.fall_reason():
            print("fell:", plant.fall_reason())
            break
    wall = time.perf_counter() - wall
    tm = plant.timing()
    print(
        f"walk   dt {plant.timestep * 1e3:.1f} ms: IK {tm.ik / tm.ticks * 1e3:.3f} ms, "
        f"physics {tm.physics / tm.ticks * 1e3:.3f} ms, measurement "
        f"{tm.measurement / tm.ticks * 1e3:.3f} ms per tick, plant RTF {tm.real_time_factor:.1f}, "
        f"loop RTF incl. reference and fall checks {tm.simulated / wall:.1f}"
    )


if __name__ == "__main__":
    main()
