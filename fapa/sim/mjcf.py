"""Build the MuJoCo model of a full-body robot from its URDF, plus the terrain.

The URDF comes from the installed ``example-robot-data`` package (never a
copy kept in this repository). The build, in memory:

1. mesh paths ``package://<pkg>/robots/<file>`` become plain relative names
   whose bytes are handed to MuJoCo as assets, so the generated model holds
   neither ``package://`` nor absolute paths; a URDF without sole links gets
   them (``[model.sole_links]``: a fixed link at an offset from each ankle
   link), in the text that Pinocchio parses too (:func:`robot_urdf`);
2. a ``world`` link with a fixed joint to the base link is added, then the base
   body gets a free joint through :class:`mujoco.MjSpec` (the URDF importer
   would otherwise merge the root link into the world body);
3. ``fusestatic`` stays off so every link, the sole frames included, is a body;
4. each sole gets a collision box with the real sole rectangle and a site at
   its centre; the collision geoms of the foot (the sole link's parent) stop
   colliding with the terrain;
5. one position/velocity servo per actuated joint, the joint armature, the
   self-collision pairs that overlap at rest excluded;
6. terrain blocks are boxes whose top face is at the block height.

Collision bits: terrain geoms have ``contype=1, conaffinity=0``; robot
collision geoms ``contype=2, conaffinity=3`` (they touch the terrain and each
other); the foot's geoms ``conaffinity=2`` (robot only: the sole box is the
foot for the terrain); with ``[model] self_collision``, the geoms of the
bodies it does not match ``contype=0, conaffinity=1`` (the terrain only).
"""

from __future__ import annotations

import logging
import math
import re
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from fapa.errors import RobotError
from fapa.robot import RobotParams
from fapa.robot_model import (
    LEFT_SOLE_SITE,
    RIGHT_SOLE_SITE,
    ModelConfig,
    integrator_enum,
    model_config,
    robot_urdf,
    robots_data_dir,
)
from fapa.sim import sensors
from fapa.world import Block

log = logging.getLogger(__name__)

TERRAIN_CONTYPE = 1
"""contype bit of the terrain geoms."""
ROBOT_CONTYPE = 2
"""contype bit of the robot collision geoms."""
VISUAL_GROUP = 2
"""Geom group of the visual meshes (as MuJoCo Menagerie)."""
COLLISION_GROUP = 3
"""Geom group of the robot collision geoms."""
TERRAIN_GROUP = 0
"""Geom group of the terrain."""
TERRAIN_DEPTH = 0.1
"""How far below ``min(0, z)`` a terrain box reaches [m]."""
LEFT_SOLE_GEOM = "left_sole_box"
RIGHT_SOLE_GEOM = "right_sole_box"
GROUND_GEOM = "ground"


_PACKAGE_MESH = re.compile(r'filename="package://[^/"]+/robots/([^"]+)"')


@lru_cache(maxsize=4)
def _urdf_text_and_assets(cfg: ModelConfig) -> tuple[str, tuple[tuple[str, bytes], ...]]:
    """URDF text with ``package://`` mesh names made relative, and the mesh bytes."""
    urdf = cfg.urdf
    text = robot_urdf(cfg)
    root = robots_data_dir(urdf)
    assets: dict[str, bytes] = {}

    def relative(match: re.Match[str]) -> str:
        rel = match.group(1)
        if rel not in assets:
            mesh = root / rel
            if not mesh.is_file():
                raise RobotError(f"mesh {rel!r} of {urdf!r} not found in example-robot-data")
            assets[rel] = mesh.read_bytes()
        return f'filename="{rel}"'

    text = _PACKAGE_MESH.sub(relative, text)
    if "package://" in text:
        raise RobotError(f"{urdf!r} has package:// paths outside a robots folder")
    return text, tuple(assets.items())


def _prepare_urdf(text: str, base_body: str) -> str:
    """Add the MuJoCo compiler options and a ``world`` link fixed to the base link."""
    extra = (
        '<mujoco><compiler fusestatic="false" discardvisual="false" '
        'balanceinertia="false" strippath="false"/></mujoco>'
        '<link name="world"/>'
        '<joint name="world_to_base" type="fixed">'
        f'<parent link="world"/><child link="{base_body}"/></joint>'
    )
    text, n = re.subn(r"(<robot\b[^>]*>)", lambda m: m.group(1) + extra, text, count=1)
    if n != 1:
        raise RobotError("URDF has no <robot> element")
    return text


def _collision_mask(spec: mujoco.MjSpec, cfg: ModelConfig) -> None:
    """Visual/collision groups and contact bits of the imported geoms."""
    sole_parents = {_parent_name(spec, cfg.left_sole_body), _parent_name(spec, cfg.right_sole_body)}
    for geom in spec.geoms:
        body = geom.parent.name
        if geom.contype == 0 and geom.conaffinity == 0:  # URDF <visual>
            geom.group = VISUAL_GROUP
            continue
        geom.group = COLLISION_GROUP
        if body in sole_parents:
            # the ankle mesh reaches the sole plane: the sole box is the foot for the terrain
            geom.contype, geom.conaffinity = ROBOT_CONTYPE, ROBOT_CONTYPE
        elif cfg.self_collision is None or re.fullmatch(cfg.self_collision, body):
            geom.contype, geom.conaffinity = ROBOT_CONTYPE, ROBOT_CONTYPE | TERRAIN_CONTYPE
        else:
            geom.contype, geom.conaffinity = 0, TERRAIN_CONTYPE  # the terrain only
        geom.friction = [cfg.friction, 0.005, 0.0001]


def _parent_name(spec: mujoco.MjSpec, body: str) -> str:
    b = spec.body(body)
    if b is None:
        raise RobotError(f"body {body!r} not in the model")
    return str(b.parent.name)


def _add_soles(spec: mujoco.MjSpec, cfg: ModelConfig) -> None:
    half = [0.5 * cfg.sole_length, 0.5 * cfg.sole_width, 0.5 * cfg.sole_thickness]
    for body_name, geom_name, site_name in (
        (cfg.left_sole_body, LEFT_SOLE_GEOM, LEFT_SOLE_SITE),
        (cfg.right_sole_body, RIGHT_SOLE_GEOM, RIGHT_SOLE_SITE),
    ):
        body = spec.body(body_name)
        if body is None:
            raise RobotError(f"sole body {body_name!r} not in the model")
        body.add_geom(
            name=geom_name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=half,
            pos=[cfg.sole_center_x, 0.0, half[2]],
            contype=ROBOT_CONTYPE,
            conaffinity=ROBOT_CONTYPE | TERRAIN_CONTYPE,
            group=COLLISION_GROUP,
            friction=[cfg.friction, 0.005, 0.0001],
            solref=list(cfg.contact_solref),
            rgba=[0.2, 0.2, 0.2, 1.0],
            mass=0.0,
            density=0.0,
        )
        body.add_site(
            name=site_name,
            pos=[cfg.sole_center_x, 0.0, 0.0],
            size=[0.01, 0.01, 0.01],
            group=COLLISION_GROUP,
        )


def _add_servos(spec: mujoco.MjSpec, cfg: ModelConfig) -> None:
    for joint in spec.joints:
        if joint.type == mujoco.mjtJoint.mjJNT_FREE:
            continue
        group = cfg.servo_for(joint.name)
        joint.armature = cfg.armature
        act = spec.add_actuator(
            name=joint.name,
            target=joint.name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
        )
        act.set_to_position(kp=group.kp, kv=group.kv)
        act.ctrllimited = 0
        if joint.actfrclimited:  # the URDF effort: the servo torque saturates there
            act.forcelimited = 1
            act.forcerange = list(joint.actfrcrange)


def _add_excludes(spec: mujoco.MjSpec, cfg: ModelConfig) -> None:
    for a, b in cfg.exclude:
        for name in (a, b):
            if spec.body(name) is None:
                raise RobotError(f"excluded contact pair names an unknown body {name!r}")
        spec.add_exclude(bodyname1=a, bodyname2=b)


def build_robot_spec(
    robot: RobotParams,
    base_position: Sequence[float] = (0.0, 0.0, 1.0),
    base_quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
) -> mujoco.MjSpec:
    """The robot alone, as an editable MuJoCo spec.

    Args:
        robot: a full-body robot (with a ``[model]`` table).
        base_position: initial base position in the world [m].
        base_quat: initial base orientation, quaternion (w, x, y, z).

    Raises:
        RobotError: not a full-body robot, missing URDF/meshes, unknown body names.
    """
    cfg = model_config(robot)
    start = time.perf_counter()
    text, assets = _urdf_text_and_assets(cfg)
    spec = mujoco.MjSpec.from_string(_prepare_urdf(text, cfg.base_body), assets=dict(assets))
    base = spec.body(cfg.base_body)
    if base is None:
        raise RobotError(f"base body {cfg.base_body!r} not in {cfg.urdf!r}")
    base.add_freejoint(name="root")
    base.pos = list(base_position)
    base.quat = list(base_quat)
    spec.modelname = robot.name
    spec.option.timestep = cfg.timestep
    integrator = integrator_enum(cfg.integrator)
    assert integrator is not None  # checked by model_config
    spec.option.integrator = integrator
    spec.compiler.fusestatic = False
    _collision_mask(spec, cfg)
    _add_soles(spec, cfg)
    _add_servos(spec, cfg)
    _add_excludes(spec, cfg)
    sensors.add_sensors(spec, cfg.base_body, (cfg.left_sole_body, cfg.right_sole_body))
    spec.worldbody.add_light(
        name="sun",
        pos=[0.0, 0.0, 4.0],
        dir=[0.3, 0.2, -1.0],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.8, 0.8, 0.8],
        castshadow=1,
    )
    log.debug("robot spec of %s built in %.3f s", robot.name, time.perf_counter() - start)
    return spec


def add_terrain(
    spec: mujoco.MjSpec,
    blocks: Iterable[Block],
    friction: float = 1.0,
    ground: bool = True,
    solref: Sequence[float] = (0.02, 1.0),
) -> None:
    """Add the terrain to a spec: an optional ground plane at z = 0 and one box per block.

    Args:
        spec: the spec to edit.
        blocks: objects with ``x, y, lx, ly, z`` [m] and optionally ``yaw`` [rad];
            the box top is at ``z``, its bottom ``TERRAIN_DEPTH`` below ``min(0, z)``.
        friction: sliding friction [-].
        ground: add an infinite plane at z = 0.
        solref: MuJoCo contact ``solref`` of the terrain (time constant [s], damping ratio).

    Raises:
        RobotError: a block with a non-positive size.
    """
    common = dict(
        contype=TERRAIN_CONTYPE,
        conaffinity=0,
        group=TERRAIN_GROUP,
        friction=[friction, 0.005, 0.0001],
        solref=[float(v) for v in solref],
    )
    if ground:
        spec.worldbody.add_geom(
            name=GROUND_GEOM,
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[0.0, 0.0, 0.05],
            rgba=[0.55, 0.6, 0.65, 1.0],
            **common,
        )
    for i, block in enumerate(blocks):
        lx, ly, z = float(block.lx), float(block.ly), float(block.z)
        if lx <= 0 or ly <= 0:
            raise RobotError(f"terrain block {i} has size lx={lx}, ly={ly}; both must be > 0")
        bottom = min(0.0, z) - TERRAIN_DEPTH
        yaw = float(block.yaw)
        spec.worldbody.add_geom(
            name=f"block_{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.5 * lx, 0.5 * ly, 0.5 * (z - bottom)],
            pos=[float(block.x), float(block.y), 0.5 * (z + bottom)],
            quat=[math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)],
            rgba=[0.7, 0.62, 0.5, 1.0],
            **common,
        )


def build_spec(
    robot: RobotParams,
    blocks: Iterable[Block] = (),
    ground: bool = True,
    base_position: Sequence[float] = (0.0, 0.0, 1.0),
    base_quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
) -> mujoco.MjSpec:
    """Robot and terrain as one spec (see :func:`build_robot_spec`, :func:`add_terrain`)."""
    spec = build_robot_spec(robot, base_position, base_quat)
    cfg = model_config(robot)
    add_terrain(spec, blocks, cfg.friction, ground, cfg.contact_solref)
    return spec


def build_model(
    robot: RobotParams, blocks: Iterable[Block] = (), ground: bool = True
) -> mujoco.MjModel:
    """Compiled MuJoCo model of the robot on the terrain, its base at the default pose.

    Args:
        robot: a full-body robot (with a ``[model]`` table).
        blocks: terrain blocks (see :func:`add_terrain`).
        ground: add a ground plane at z = 0.

    Raises:
        RobotError: see :func:`build_robot_spec`; a compile failure.
    """
    return compile_model(build_spec(robot, blocks, ground), robot.name)


def compile_model(spec: mujoco.MjSpec, name: str) -> mujoco.MjModel:
    """Compile a spec of the robot ``name`` (see :func:`build_spec`), logging its size.

    Raises:
        RobotError: MuJoCo could not compile it.
    """
    start = time.perf_counter()
    try:
        model = spec.compile()
    except ValueError as exc:
        raise RobotError(f"MuJoCo could not compile the {name} model: {exc}") from exc
    log.info(
        "MuJoCo model of %s: nq %d, nv %d, nu %d, %d bodies, %d geoms, built in %.2f s",
        name,
        model.nq,
        model.nv,
        model.nu,
        model.nbody,
        model.ngeom,
        time.perf_counter() - start,
    )
    return model


@dataclass(frozen=True)
class VisualMesh:
    """One visual mesh of a body, for a recorder that logs meshes once then moves bodies.

    Attributes:
        body: index of the body carrying the mesh (row of the body poses).
        body_name: its name.
        position: mesh origin in the body frame [m], (3,).
        quaternion: mesh orientation in the body frame (w, x, y, z), (4,).
        vertices: (V, 3) vertex positions in the mesh frame [m].
        faces: (F, 3) vertex indices of the triangles.
        rgba: colour (4,), components in [0, 1].
    """

    body: int
    body_name: str
    position: np.ndarray
    quaternion: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    rgba: np.ndarray


def visual_meshes(model: mujoco.MjModel, group: int = VISUAL_GROUP) -> list[VisualMesh]:
    """The mesh geoms of one geom group (default: the visual meshes) with their local poses."""
    out: list[VisualMesh] = []
    for g in range(model.ngeom):
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH or model.geom_group[g] != group:
            continue
        mesh = int(model.geom_dataid[g])
        v0, nv_ = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
        f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
        body = int(model.geom_bodyid[g])
        out.append(
            VisualMesh(
                body=body,
                body_name=str(model.body(body).name),
                position=model.geom_pos[g].copy(),
                quaternion=model.geom_quat[g].copy(),
                vertices=model.mesh_vert[v0 : v0 + nv_].copy(),
                faces=model.mesh_face[f0 : f0 + nf].copy(),
                rgba=model.geom_rgba[g].copy(),
            )
        )
    return out
