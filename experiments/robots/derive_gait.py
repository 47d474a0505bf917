"""Measure a full-body robot's gait parameters on its own model (the figures of robots/*/README.md).

    python experiments/robots/derive_gait.py g1 [--reference talos] [--heights 0.58 0.68]

Prints, for the robot of ``robots/<name>/robot.toml`` as fapa builds it:

1. the mass (Pinocchio) and the model size;
2. the foot's contact geometry in the sole frame: the lowest points of the
   collision geoms of the link that carries the sole (spheres, boxes or mesh
   vertices within 1 mm of the lowest), the rectangle they span and the
   largest rectangle inside their support polygon (what the ZMP may use);
3. per CoM height, the smallest joint-range margin of the leg joints over the
   double-support postures of the shipped scenes' nominal step (0.25 m long,
   0.2 m wide; height change 0, +0.06 and -0.06 m apart), the CoM a third,
   half and two thirds of the way from the rear sole to the front one, at the
   CoM height above the terrain under it, solved by the whole-body IK with
   both soles flat on their targets; a posture the IK cannot reach within
   1e-4 (a joint stops at its limit) counts as a margin of -inf;
4. the reach at the chosen CoM height (``[gait] com_height``): the largest
   step length (no height change), step width and height change (up and down,
   0.25 m long steps) whose postures (as in 3.) keep every leg joint
   ``--margins`` rad inside its range;
5. the leg servo gains of the reference robot scaled by the inertia each
   servo moves (the robot's weight at its CoM height for a stance joint, the
   leg below the hip, or the foot, for a swinging one: the composite rigid-body
   inertia at the walking posture), which keeps the servo's natural frequency
   and damping ratio.

The posture search runs the IK a few hundred times per CoM height: ≈ 1 min.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

import mujoco
import numpy as np
import pinocchio as pin

from fapa import robot_model
from fapa.errors import SolverError
from fapa.kinematics import SoleReference, WholeBodyController, WholeBodyReference
from fapa.robot import GRAVITY, RobotParams, load_robot
from fapa.sim import mjcf

STEP_LENGTH = 0.25  # the shipped scenes' step_length [m]
STEP_WIDTH = 0.2  # the shipped scenes' step_width [m]
SCENE_DZ = 0.06  # the largest height change between footsteps of the shipped scenes [m]
FRACTIONS = (1 / 3, 1 / 2, 2 / 3)  # CoM position between the rear and the front sole


def foot_contact_points(robot: RobotParams, model: mujoco.MjModel) -> np.ndarray:
    """(N, 3) lowest points of the left foot's collision geoms, in the sole frame [m]."""
    cfg = robot_model.model_config(robot)
    sole = model.body(cfg.left_sole_body).id
    foot = int(model.body_parentid[sole])
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rot = data.xmat[sole].reshape(3, 3)
    origin = data.xpos[sole]
    points = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != foot or model.geom_group[g] != mjcf.COLLISION_GROUP:
            continue
        gpos, grot = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
        kind = model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            local = (gpos - origin) @ rot
            points.append(local - [0.0, 0.0, model.geom_size[g][0]])
        elif kind == mujoco.mjtGeom.mjGEOM_MESH:
            m = int(model.geom_dataid[g])
            v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
            world = model.mesh_vert[v0 : v0 + nv] @ grot.T + gpos
            points.extend((world - origin) @ rot)
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            half = model.geom_size[g]
            corners = np.array([[sx, sy, -1.0] for sx in (-1, 1) for sy in (-1, 1)]) * half
            points.extend((corners @ grot.T + gpos - origin) @ rot)
    pts = np.asarray(points)
    return pts[pts[:, 2] < pts[:, 2].min() + 1e-3]


def report_foot(robot: RobotParams, model: mujoco.MjModel) -> None:
    pts = foot_contact_points(robot, model)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    # the widest rectangle inside the support polygon: its width is the narrowest
    # pair of contact points across the foot (heel or toe)
    heel = pts[pts[:, 0] < lo[0] + 1e-3]
    toe = pts[pts[:, 0] > hi[0] - 1e-3]
    width = 2 * min(np.abs(heel[:, 1]).max(), np.abs(toe[:, 1]).max())
    print(f"foot contact points (sole frame, {len(pts)} within 1 mm of the lowest):")
    print(f"  lowest z {lo[2]:+.4f} m (0 = the sole frame is on the bottom of the foot)")
    print(f"  x in [{lo[0]:+.4f}, {hi[0]:+.4f}], y in [{lo[1]:+.4f}, {hi[1]:+.4f}] m")
    print(
        f"  inscribed rectangle: length {hi[0] - lo[0]:.3f} m, width {width:.3f} m, "
        f"centre x {0.5 * (lo[0] + hi[0]):+.4f} m"
    )
    print(
        f"  robot.toml: [foot] {robot.foot_length} x {robot.foot_width} m, "
        f"sole_center_x {robot_model.model_config(robot).sole_center_x}"
    )


def stance_posture(
    ctrl: WholeBodyController, left: np.ndarray, right: np.ndarray, com: np.ndarray
) -> np.ndarray:
    """Configuration with both soles flat at ``left`` / ``right`` and the CoM at ``com``.

    Raises:
        SolverError: not reached within 1e-4.
    """
    q = ctrl.initial_configuration(
        SoleReference(left), SoleReference(right), float(com[2] - 0.5 * (left[2] + right[2]))
    )
    ref = WholeBodyReference(com, np.zeros(3), SoleReference(left), SoleReference(right))
    dt = 0.02
    k = 0.5 / dt
    gains = replace(ctrl.gains, com=k, stance=k, base_orientation=k, posture=0.1 * k)
    err = math.inf
    for _ in range(400):
        sol = ctrl.solve(q, ref, dt, gains=gains, stance_to_reference=True)
        err = max(np.abs(sol.com_error).max(), np.abs(sol.left_error).max())
        err = max(err, np.abs(sol.right_error).max())
        if err < 1e-4:
            return q
        mujoco.mj_integratePos(ctrl.model, q, sol.velocity, dt)
    raise SolverError(f"posture not reached (error {err:.1e})")


def leg_joints(ctrl: WholeBodyController) -> list[int]:
    cfg = ctrl.config
    model = ctrl.model
    out = set()
    for sole in (cfg.left_sole_body, cfg.right_sole_body):
        body = model.body(sole).id
        base = model.body(cfg.base_body).id
        while body not in (0, base):
            out.update(
                range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body])
            )
            body = model.body_parentid[body]
    return sorted(out)


def step_margin(
    ctrl: WholeBodyController,
    h: float,
    dx: float,
    dy: float,
    dz: float,
    fractions: tuple[float, ...] = FRACTIONS,
) -> tuple[float, str]:
    """Smallest leg-joint range margin [rad] over the double-support postures of one step."""
    model = ctrl.model
    right = np.array([0.0, -0.5 * dy, 0.0])
    left = np.array([dx, 0.5 * dy, dz])
    worst, where = math.inf, ""
    for s in fractions:
        com = (1 - s) * right + s * left + [0.0, 0.0, h]
        try:
            q = stance_posture(ctrl, left, right, com)
        except SolverError:
            return -math.inf, f"unreachable (CoM at {s:.2f})"
        for j in leg_joints(ctrl):
            lo, hi = model.jnt_range[j]
            value = q[model.jnt_qposadr[j]]
            margin = min(value - lo, hi - value)
            if margin < worst:
                worst, where = margin, f"{model.joint(j).name} {value:+.2f} (CoM at {s:.2f})"
    return worst, where


def scan_heights(ctrl: WholeBodyController, heights: np.ndarray) -> None:
    print(
        f"CoM height scan: smallest leg-joint margin [rad] over the postures of a {STEP_LENGTH} m "
        "step (CoM at 1/3, 1/2, 2/3), per height change, and the joint that sets it"
    )
    knees = [j for j in leg_joints(ctrl) if "knee" in ctrl.model.joint(j).name]
    for h in heights:
        q = ctrl.initial_configuration(
            SoleReference(np.array([0.0, 0.1, 0.0])), SoleReference(np.array([0.0, -0.1, 0.0])), h
        )
        knee = max((q[ctrl.model.jnt_qposadr[j]] for j in knees), default=float("nan"))
        cells = []
        for dz in (0.0, SCENE_DZ, -SCENE_DZ):
            m, where = step_margin(ctrl, h, STEP_LENGTH, STEP_WIDTH, dz)
            cells.append(f"dz {dz:+.2f}: {m:+.3f} {where.split(' (')[0]}")
        print(
            f"  h {h:.3f} m  eta {math.sqrt(GRAVITY / h):.3f} 1/s  standing knee {knee:.2f} rad | "
            + " | ".join(cells)
        )


def largest(ctrl: WholeBodyController, h: float, margin: float, values, step) -> float:
    """The largest of ``values`` (increasing) whose step ``step(v) = (dx, dy, dz)`` keeps ``margin``."""
    best = float("nan")
    for v in values:
        m, _ = step_margin(ctrl, h, *step(v))
        if m < margin:
            break
        best = v
    return best


def report_reach(ctrl: WholeBodyController, robot: RobotParams, margins: list[float]) -> None:
    h = robot.com_height
    print(
        f"reach at com_height {h} m (CoM at 1/3, 1/2, 2/3 between the soles; every leg joint "
        "at least the margin inside its range):"
    )
    print("  margin [rad] | step length (dz 0) | step width (length 0) | dz up | dz down [m]")
    for margin in margins:
        dx = largest(ctrl, h, margin, np.arange(0.15, 0.50, 0.01), lambda v: (v, STEP_WIDTH, 0.0))
        dy = largest(ctrl, h, margin, np.arange(0.20, 0.50, 0.01), lambda v: (0.0, v, 0.0))
        up = largest(
            ctrl, h, margin, np.arange(0.0, 0.20, 0.01), lambda v: (STEP_LENGTH, STEP_WIDTH, v)
        )
        down = largest(
            ctrl, h, margin, np.arange(0.0, 0.20, 0.01), lambda v: (STEP_LENGTH, STEP_WIDTH, -v)
        )
        print(f"  {margin:12.2f} | {dx:18.2f} | {dy:21.2f} | {up:5.2f} | {down:5.2f}")
    region = np.asarray(robot.kinematic_region)
    b = robot.bounds
    print(
        f"  robot.toml: region x [{region[:, 0].min()}, {region[:, 0].max()}], "
        f"y [{region[:, 1].min()}, {region[:, 1].max()}], dz [{b.dz.low}, {b.dz.high}]"
    )


def inertias(robot: RobotParams) -> tuple[dict[str, float], str, str]:
    """Inertias [kg m²] the leg servos move (stance load, swinging leg, foot), hip and ankle joints."""
    ctrl = WholeBodyController(mjcf.build_model(robot), robot)
    pc = ctrl.pinocchio
    q = ctrl.initial_configuration(
        SoleReference(np.array([0.0, 0.1, 0.0])),
        SoleReference(np.array([0.0, -0.1, 0.0])),
        robot.com_height,
    )
    qp, _ = pc.to_pinocchio(q)
    mass_matrix = pin.crba(pc.model, pc.data, qp)
    hip, ankle = pitch_joints(ctrl, q)

    def diag(name: str) -> float:
        iv = pc.model.joints[pc.model.getJointId(name)].idx_v
        return float(mass_matrix[iv, iv])

    values = {"stance": pc.mass * robot.com_height**2, "swing": diag(hip), "foot": diag(ankle)}
    return values, hip, ankle


def pitch_joints(ctrl: WholeBodyController, q: np.ndarray) -> tuple[str, str]:
    """The left leg's hip and ankle pitch joints: the first and last of its joints about y."""
    model = ctrl.model
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    left = [
        j
        for j in leg_joints(ctrl)
        if _on_chain(ctrl, model.joint(j).name, ctrl.config.left_sole_body)
    ]
    pitch = [model.joint(j).name for j in left if abs(data.xaxis[j][1]) > 0.9]
    return pitch[0], pitch[-1]


def _on_chain(ctrl: WholeBodyController, joint: str, sole: str) -> bool:
    model = ctrl.model
    body = model.body(sole).id
    target = model.joint(joint).bodyid[0]
    while body > 0:
        if body == target:
            return True
        body = model.body_parentid[body]
    return False


def report_servos(robot: RobotParams, reference: RobotParams) -> None:
    (mine, hip, ankle), (ref, rhip, rankle) = inertias(robot), inertias(reference)
    print(f"leg servo inertias [kg m²] ({robot.name} / {reference.name}):")
    for key in ("stance", "swing", "foot"):
        print(f"  {key:6s} {mine[key]:9.4f} / {ref[key]:9.4f}  ratio {mine[key] / ref[key]:.4f}")
    print(f"  (swing: about {hip} / {rhip}; foot: about {ankle} / {rankle})")
    rcfg = robot_model.model_config(reference)
    leg, ank = rcfg.servo_for(rhip), rcfg.servo_for(rankle)
    rs, rw, rf = (mine[k] / ref[k] for k in ("stance", "swing", "foot"))
    print(f"scaled from {reference.name} (same natural frequency and damping ratio: kp, kv ∝ I):")
    print(f"  legs stance   kp {leg.kp * rs:8.0f}  kv {leg.kv * rs:6.1f}")
    print(
        f"  legs swing    kp {(leg.swing_kp or leg.kp) * rw:8.0f}  "
        f"kv {(leg.swing_kv or leg.kv) * rw:6.1f}"
    )
    print(
        f"  ankles swing  kp {(ank.swing_kp or ank.kp) * rf:8.0f}  "
        f"kv {(ank.swing_kv or ank.kv) * rf:6.1f}"
    )
    cfg = robot_model.model_config(robot)
    for name in (hip, ankle):
        g = cfg.servo_for(name)
        print(f"  robot.toml {name}: kp {g.kp} kv {g.kv}, swing kp {g.swing_kp} kv {g.swing_kv}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robot", help="a full-body robot of robots/")
    parser.add_argument("--reference", default="talos", help="robot whose servo gains are scaled")
    parser.add_argument("--heights", type=float, nargs=2, default=None, metavar=("LO", "HI"))
    parser.add_argument(
        "--margins", type=float, nargs="+", default=[0.01, 0.05], help="joint-range margins [rad]"
    )
    args = parser.parse_args()
    robot = load_robot(args.robot)
    model = mjcf.build_model(robot)
    ctrl = WholeBodyController(model, robot)
    print(
        f"{robot.name}: mass {ctrl.pinocchio.mass:.3f} kg, nq {ctrl.pinocchio.model.nq}, "
        f"nv {ctrl.pinocchio.model.nv}; MuJoCo nq {model.nq}, nv {model.nv}, nu {model.nu}"
    )
    report_foot(robot, model)
    h = robot.com_height
    lo, hi = args.heights if args.heights else (h - 0.04, h + 0.041)
    scan_heights(ctrl, np.arange(lo, hi, 0.01))
    report_reach(ctrl, robot, args.margins)
    report_servos(robot, load_robot(args.reference))


if __name__ == "__main__":
    main()
