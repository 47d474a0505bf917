"""Build the Talos model, print its size and build time, and list self contacts at rest."""

import logging
import time

import mujoco
import numpy as np

from fapa.robot import load_robot
from fapa.sim import mjcf

logging.basicConfig(level=logging.INFO)
robot = load_robot("talos")
for _ in range(2):
    t = time.perf_counter()
    model = mjcf.build_model(robot)
    print("build", time.perf_counter() - t)
print(model.nq, model.nv, model.nu, model.body_subtreemass[0])
cfg = mjcf.model_config(robot)
data = mujoco.MjData(model)
for a in range(model.nu):
    j = model.actuator_trnid[a, 0]
    print(model.actuator(a).name, model.joint(j).name, model.actuator_gainprm[a, 0], model.actuator_biasprm[a, :3],
          model.jnt_actfrcrange[j], model.dof_damping[model.jnt_dofadr[j]], model.dof_frictionloss[model.jnt_dofadr[j]])
