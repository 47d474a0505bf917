"""Push the standing robot: delivered impulse, CoM velocity change, momentum balance."""

import sys

import numpy as np

from fapa.kinematics import SoleReference, WholeBodyReference
from fapa.robot import load_robot
from fapa.sim.fullbody import FullBodyPlant

force = np.array([float(v) for v in (sys.argv[1] if len(sys.argv) > 1 else "200,0,0").split(",")])
duration = float(sys.argv[2]) if len(sys.argv) > 2 else 0.1
robot = load_robot("talos")
left = SoleReference(np.array([0.0, 0.1, 0.0]))
right = SoleReference(np.array([0.0, -0.1, 0.0]))
plant = FullBodyPlant(robot, left, right)
c0, _ = plant.measured_com()
ref = WholeBodyReference(com=c0, com_velocity=np.zeros(3), left=left, right=right)
start = 0.5
plant.apply_push(force, start, duration)
grf = np.zeros(3)
v_before = v_after = None
vmax = 0.0
for k in range(int(2.5 / 0.01)):
    t = plant.time
    if abs(t - start) < 1e-6:
        v_before = plant.measured_com()[1]
        grf[:] = 0
    plant.step(ref)
    if start - 1e-9 <= t < start + duration - 1e-9:
        li, ri = plant.contact_impulse()
        grf += li + ri
    if abs(plant.time - (start + duration)) < 1e-6:
        v_after = plant.measured_com()[1]
    vmax = max(vmax, np.linalg.norm(plant.measured_com()[1]))
    if plant.fall_reason():
        print("FALL", plant.time, plant.fall_reason())
        break
((push, delivered),) = plant.delivered_impulse()
m = plant.mass
dv = v_after - v_before
print("delivered impulse", delivered, "nominal", push.impulse)
print(
    "dv",
    dv.round(4),
    "impulse/m",
    (delivered / m).round(4),
    "ratio",
    (dv[0] * m / delivered[0]).round(3),
)
g = np.array([0, 0, -9.81]) * m * duration
print(
    "momentum balance: m dv",
    (m * dv).round(2),
    "= push + grf + gravity",
    (delivered + grf + g).round(2),
)
print(
    "max |v_com|",
    round(vmax, 3),
    "final com",
    plant.measured_com()[0].round(3),
    "fall",
    plant.fall_reason(),
)
