"""Stand in physics with the whole-body controller; print drift, timing; save frames."""

import logging
import sys
import time

import numpy as np

from fapa.kinematics import SoleReference, WholeBodyReference
from fapa.robot import load_robot
from fapa.sim.fullbody import FullBodyPlant

logging.basicConfig(level=logging.INFO)
robot = load_robot("talos")
t = time.perf_counter()
left = SoleReference(np.array([0.0, 0.1, 0.0]), 0.0)
right = SoleReference(np.array([0.0, -0.1, 0.0]), 0.0)
plant = FullBodyPlant(robot, left, right)
print("plant built", time.perf_counter() - t)
c0, v0 = plant.measured_com()
print("com0", c0, "base", plant.base_pose()[0])
ref = WholeBodyReference(com=c0, com_velocity=np.zeros(3), left=left, right=right)
T = float(sys.argv[1]) if len(sys.argv) > 1 else 2.0
zs = []
for k in range(int(T / 0.01)):
    sol = plant.step(ref)
    zs.append(plant.base_pose()[0][2])
    if k % 25 == 0:
        c, v = plant.measured_com()
        lf, rf = plant.contact_forces()
        print(
            f"t {plant.time:.2f} base z {zs[-1]:.4f} com {c.round(4)} v {v.round(3)} Fz {lf.force[2]:.0f} {rf.force[2]:.0f} err {sol.com_error.round(4)} fall {plant.fall_reason()}"
        )
print("base z drift", max(zs) - min(zs), "warnings", plant.mujoco_warnings)
tm = plant.timing()
print(
    f"per tick: ik {tm.ik / tm.ticks * 1e3:.3f} ms physics {tm.physics / tm.ticks * 1e3:.3f} ms meas {tm.measurement / tm.ticks * 1e3:.3f} ms RTF {tm.real_time_factor:.2f}"
)
