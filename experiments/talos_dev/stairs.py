"""Walk up and onto a block: step height from the command line (default 0.05 m)."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from fapa.kinematics import SoleReference
from fapa.robot import load_robot
from fapa.sim.fullbody import FullBodyPlant
from fapa.world import Block

from walkref import ScriptedWalk, Step

h = float(sys.argv[1]) if len(sys.argv) > 1 else 0.05
robot = load_robot("talos")
blocks = [Block(0.67, 0.0, 0.5, 1.0, h), Block(1.17, 0.0, 0.5, 1.0, 2 * h)]
left0, right0 = np.array([0.0, 0.1, 0.0]), np.array([0.0, -0.1, 0.0])
plant = FullBodyPlant(robot, SoleReference(left0), SoleReference(right0), blocks=blocks)
# block edges at x = 0.42 and 0.92; soles reach 0.105 m ahead of/behind their centre
xs = [0.15, 0.30, 0.55, 0.70, 0.80, 1.05, 1.20, 1.20]
zs = [0.0, 0.0, h, h, h, 2 * h, 2 * h, 2 * h]
steps = [
    Step("right" if i % 2 == 0 else "left", np.array([x, -0.1 if i % 2 == 0 else 0.1, z]))
    for i, (x, z) in enumerate(zip(xs, zs))
]
walk = ScriptedWalk(
    left0, right0, steps, plant.measured_com()[0], robot.com_height, swing_height=robot.swing_height
)
while plant.time < walk.T - 1e-9:
    plant.step(walk.reference(plant.time))
    r = plant.fall_reason()
    if r:
        print(f"FALL at {plant.time:.2f}: {r}")
        break
lp, rp = plant.sole_poses()
print(
    "final soles",
    lp.position.round(3),
    rp.position.round(3),
    "com",
    plant.measured_com()[0].round(3),
    "warnings",
    plant.mujoco_warnings,
)
