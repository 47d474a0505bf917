"""Standing stability for a few controller gains / servo gains: growth of the CoM oscillation."""

import dataclasses
import sys

import numpy as np

from fapa.kinematics import SoleReference, WholeBodyGains, WholeBodyReference
from fapa.robot import load_robot
from fapa.sim.fullbody import FullBodyPlant


def run(gains: WholeBodyGains, T: float = 3.0, robot=None, kick: float = 0.0):
    robot = robot or load_robot("talos")
    left = SoleReference(np.array([0.0, 0.1, 0.0]), 0.0)
    right = SoleReference(np.array([0.0, -0.1, 0.0]), 0.0)
    plant = FullBodyPlant(robot, left, right, gains=gains)
    c0, _ = plant.measured_com()
    ref = WholeBodyReference(com=c0, com_velocity=np.zeros(3), left=left, right=right)
    if kick:
        plant.apply_push([kick, 0, 0], 0.5, 0.1)
    xs = []
    for _ in range(int(T / 0.01)):
        plant.step(ref)
        xs.append(plant.measured_com()[0] - c0)
        if plant.fall_reason():
            break
    xs = np.array(xs)
    n = len(xs)
    a = np.abs(xs[n // 2 :, 0]).max() if n > 10 else np.nan
    b = np.abs(xs[-n // 4 :, 0]).max() if n > 10 else np.nan
    return a, b, plant.fall_reason(), plant.timing()


if __name__ == "__main__":
    base = WholeBodyGains()
    for spec in sys.argv[1:]:
        kw = dict(kv.split("=") for kv in spec.split(","))
        g = dataclasses.replace(base, **{k: float(v) for k, v in kw.items()})
        a, b, fall, tm = run(g, kick=0.0)
        print(f"{spec:50s} |dx| 2nd half {a:.4f} last quarter {b:.4f} fall {fall}")
