"""Stand with constant servo targets at the walking posture (no IK): does the model hold up?"""

from pathlib import Path
import tempfile
import sys
import time

import mujoco
import numpy as np

from fapa.robot import load_robot
from fapa.sim import mjcf

robot = load_robot("talos")
cfg = mjcf.model_config(robot)
model = mjcf.build_model(robot)
data = mujoco.MjData(model)
post = dict(cfg.posture)
for j in range(1, model.njnt):
    data.qpos[model.jnt_qposadr[j]] = post.get(model.joint(j).name, 0.0)
mujoco.mj_kinematics(model, data)
ls = data.site("left_sole").xpos.copy()
rs = data.site("right_sole").xpos.copy()
data.qpos[2] -= 0.5 * (ls[2] + rs[2])
mujoco.mj_forward(model, data)
print("soles", data.site("left_sole").xpos, data.site("right_sole").xpos, "base z", data.qpos[2])
print("com", data.subtree_com[1], "com height", data.subtree_com[1][2])
print(
    "ncon at start",
    data.ncon,
    [
        (
            model.body(model.geom_bodyid[c.geom1]).name,
            model.body(model.geom_bodyid[c.geom2]).name,
            c.dist,
        )
        for c in data.contact[: data.ncon]
    ],
)
q0 = data.qpos.copy()
ctrl = np.array([q0[model.jnt_qposadr[model.actuator_trnid[a, 0]]] for a in range(model.nu)])
data.ctrl[:] = ctrl
T = float(sys.argv[1]) if len(sys.argv) > 1 else 2.0
t0 = time.perf_counter()
n = int(T / model.opt.timestep)
for i in range(n):
    mujoco.mj_step(model, data)
    if i % int(0.25 / model.opt.timestep) == 0:
        print(
            f"t {data.time:.2f} base z {data.qpos[2]:.4f} com {data.subtree_com[1]} ncon {data.ncon} warn {[w.number for w in data.warning]}"
        )
el = time.perf_counter() - t0
print("step us", el / n * 1e6)
act = data.actuator_force
print(
    "max |tau|",
    {model.actuator(a).name: round(float(act[a]), 1) for a in range(model.nu) if abs(act[a]) > 5},
)
sys.path.insert(0, "experiments/talos_dev")
from render import frame, make_renderer, save_png

r = make_renderer(model)
save_png(
    str(Path(tempfile.gettempdir()) / "stand.png"),
    [frame(r, data), frame(r, data, azimuth=90, show_collision=True), frame(r, data, azimuth=180)],
)
