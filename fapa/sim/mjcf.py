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
foot for the terrain).
"""

from __future__ import annotations

import logging
import math
import re
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Protocol

import mujoco
import numpy as np

from fapa.errors import RobotError
from fapa.robot import RobotParams
from fapa.sim import sensors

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
LEFT_SOLE_SITE = "left_sole"
RIGHT_SOLE_SITE = "right_sole"
LEFT_SOLE_GEOM = "left_sole_box"
RIGHT_SOLE_GEOM = "right_sole_box"
GROUND_GEOM = "ground"


class BlockLike(Protocol):
    """A terrain block: centre ``x, y``, size ``lx, ly``, TOP height ``z`` [m]; ``yaw`` [rad]."""

    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def lx(self) -> float: ...
    @property
    def ly(self) -> float: ...
    @property
    def z(self) -> float: ...


@dataclass(frozen=True)
class ServoGroup:
    """Gains of the servos of the joints whose name matches ``joints``.

    Attributes:
        joints: regular expression matched against the whole joint name.
        kp: position gain [N m/rad].
        kv: velocity gain [N m s/rad].
        swing_kp: position gain while the joint's leg swings [N m/rad] (default ``kp``).
        swing_kv: velocity gain while the joint's leg swings [N m s/rad] (default ``kv``).
    """

    joints: str
    kp: float
    kv: float
    swing_kp: float | None = None
    swing_kv: float | None = None


@dataclass(frozen=True)
class SoleLinks:
    """Sole links added to a URDF that has none (``[model.sole_links]`` of ``robot.toml``).

    Attributes:
        left_parent: link the left sole link is fixed to (the foot's last link).
        right_parent: link the right sole link is fixed to.
        offset: sole frame origin in the parent link frame [m], (x, y, z), the
            same on both sides: on the bottom plane of the foot, below the ankle.
    """

    left_parent: str
    right_parent: str
    offset: tuple[float, float, float]


@dataclass(frozen=True)
class ModelConfig:
    """Inputs of the MuJoCo model build (the ``[model]`` table of ``robot.toml``).

    Attributes:
        urdf: URDF file relative to example-robot-data's ``robots`` folder.
        srdf: SRDF file (reference postures) relative to the same folder.
        base_body: name of the floating base link.
        torso_body: name of the link the controller keeps upright beside the base.
        left_sole_body: name of the left sole link (its frame on the sole).
        right_sole_body: name of the right sole link.
        sole_links: the sole links to add when the URDF has none (else None).
        timestep: physics step [s].
        integrator: MuJoCo integrator name (``euler``, ``implicitfast``...).
        friction: sliding friction coefficient of soles and terrain [-].
        contact_solref: MuJoCo ``solref`` (time constant [s], damping ratio [-]) of
            the sole and terrain geoms: how soft the sole contact is.
        sole_length: sole rectangle length along the foot x axis [m].
        sole_width: sole rectangle width along the foot y axis [m].
        sole_center_x: forward offset of the rectangle centre from the sole frame [m].
        sole_thickness: height of the sole collision box above the sole frame [m].
        armature: rotor inertia reflected on each actuated joint [kg m²].
        exclude: pairs of body names whose contacts are ignored.
        servos: servo gain groups, the first match wins.
        posture: joint name → angle of the walking posture [rad] (others 0).
    """

    urdf: str
    srdf: str
    base_body: str
    torso_body: str
    left_sole_body: str
    right_sole_body: str
    sole_links: SoleLinks | None
    timestep: float
    integrator: str
    friction: float
    contact_solref: tuple[float, float]
    sole_length: float
    sole_width: float
    sole_center_x: float
    sole_thickness: float
    armature: float
    exclude: tuple[tuple[str, str], ...]
    servos: tuple[ServoGroup, ...]
    posture: tuple[tuple[str, float], ...]

    def servo_for(self, joint: str) -> ServoGroup:
        """The servo group of a joint (first pattern that matches the whole name)."""
        for group in self.servos:
            if re.fullmatch(group.joints, joint):
                return group
        raise RobotError(
            f"no servo group matches joint {joint!r}; patterns: "
            + ", ".join(g.joints for g in self.servos)
        )


def model_config(robot: RobotParams) -> ModelConfig:
    """Read the ``[model]`` table of a full-body robot.

    Raises:
        RobotError: the robot has no ``[model]`` table or a field is missing/malformed.
    """
    where = f"robots/{robot.name}/robot.toml [model]"
    table: dict[str, Any] | None = robot.extra.get("model")
    if not isinstance(table, dict):
        raise RobotError(f"robot {robot.name!r} has no [model] table: it is not a full-body robot")

    def get(key: str) -> Any:
        if key not in table:
            raise RobotError(f"{where}: missing field {key!r}")
        return table[key]

    try:
        servos = tuple(
            ServoGroup(
                str(s["joints"]),
                float(s["kp"]),
                float(s["kv"]),
                float(s["swing_kp"]) if "swing_kp" in s else None,
                float(s["swing_kv"]) if "swing_kv" in s else None,
            )
            for s in get("servo")
        )
        exclude = tuple((str(a), str(b)) for a, b in table.get("exclude", []))
        posture = tuple((str(k), float(v)) for k, v in table.get("posture", {}).items())
        solref = tuple(float(v) for v in table.get("contact_solref", (0.02, 1.0)))
        sole_links = _sole_links(table.get("sole_links"))
    except (KeyError, TypeError, ValueError) as exc:
        raise RobotError(
            f"{where}: malformed servo/exclude/posture/sole_links entry ({exc})"
        ) from exc
    if len(solref) != 2 or not solref[0] > 0 or not solref[1] > 0:
        raise RobotError(f"{where}: contact_solref must be [time constant, damping ratio] > 0")
    integrator = str(table.get("integrator", "implicitfast"))
    if _integrator_enum(integrator) is None:
        raise RobotError(
            f"{where}: unknown integrator {integrator!r}; expected one of "
            + ", ".join(_INTEGRATORS)
        )
    return ModelConfig(
        urdf=str(get("urdf")),
        srdf=str(table.get("srdf", "")),
        base_body=str(get("base_body")),
        torso_body=str(get("torso_body")),
        left_sole_body=str(get("left_sole_body")),
        right_sole_body=str(get("right_sole_body")),
        sole_links=sole_links,
        timestep=float(table.get("timestep", 0.002)),
        integrator=integrator,
        friction=float(table.get("friction", 1.0)),
        contact_solref=(solref[0], solref[1]),
        sole_length=robot.foot_length,
        sole_width=robot.foot_width,
        sole_center_x=float(table.get("sole_center_x", 0.0)),
        sole_thickness=float(table.get("sole_thickness", 0.02)),
        armature=float(table.get("armature", 0.0)),
        exclude=exclude,
        servos=servos,
        posture=posture,
    )


def _sole_links(table: Any) -> SoleLinks | None:
    if table is None:
        return None
    offset = tuple(float(v) for v in table["offset"])
    if len(offset) != 3:
        raise ValueError(f"sole_links.offset must be [x, y, z], got {table['offset']!r}")
    x, y, z = offset
    return SoleLinks(str(table["left_parent"]), str(table["right_parent"]), (x, y, z))


_INTEGRATORS = ("euler", "rk4", "implicit", "implicitfast")


def _integrator_enum(name: str) -> mujoco.mjtIntegrator | None:
    key = "mjINT_" + name.upper()
    return getattr(mujoco.mjtIntegrator, key, None) if name in _INTEGRATORS else None


def robots_data_dir(urdf: str = "") -> Path:
    """The ``robots`` folder of the installed example-robot-data package.

    Args:
        urdf: a file the folder must hold, relative to it (default: any folder).

    Raises:
        RobotError: example-robot-data is not installed or has no such file.
    """
    try:
        import example_robot_data
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise RobotError(
            "example-robot-data is not installed (pip install example-robot-data)"
        ) from exc
    try:
        return Path(example_robot_data.getModelPath(urdf)).resolve()
    except OSError as exc:
        raise RobotError(
            f"example-robot-data (>= 5.0) has no {urdf or 'robots folder'!r}: {exc}"
        ) from exc


def urdf_file(cfg: ModelConfig) -> Path:
    """Path of the robot's URDF in the installed example-robot-data package."""
    path = robots_data_dir(cfg.urdf) / cfg.urdf
    if not path.is_file():
        raise RobotError(f"URDF {cfg.urdf!r} not found in example-robot-data ({path.parent})")
    return path


_PACKAGE_MESH = re.compile(r'filename="package://[^/"]+/robots/([^"]+)"')


def _with_sole_links(text: str, cfg: ModelConfig) -> str:
    """The URDF text with the sole links of ``cfg.sole_links`` added (unchanged if None)."""
    links = cfg.sole_links
    if links is None:
        return text
    xyz = " ".join(repr(v) for v in links.offset)
    extra = "".join(
        f'<link name="{child}"/><joint name="{child}_joint" type="fixed">'
        f'<origin xyz="{xyz}" rpy="0 0 0"/><parent link="{parent}"/>'
        f'<child link="{child}"/></joint>'
        for parent, child in (
            (links.left_parent, cfg.left_sole_body),
            (links.right_parent, cfg.right_sole_body),
        )
    )
    for parent in (links.left_parent, links.right_parent):
        if f'<link name="{parent}"' not in text:
            raise RobotError(f"sole_links: {cfg.urdf!r} has no link {parent!r}")
    text, n = re.subn(r"</robot>\s*$", lambda m: extra + "</robot>\n", text, count=1)
    if n != 1:
        raise RobotError(f"{cfg.urdf!r} does not end with </robot>")
    return text


def robot_urdf(cfg: ModelConfig) -> str:
    """The robot's URDF text as both models are built from it (sole links added)."""
    return _with_sole_links(urdf_file(cfg).read_text(), cfg)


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
        geom.contype = ROBOT_CONTYPE
        # the ankle mesh reaches the sole plane: the sole box is the foot for the terrain
        geom.conaffinity = (
            ROBOT_CONTYPE if body in sole_parents else ROBOT_CONTYPE | TERRAIN_CONTYPE
        )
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
    integrator = _integrator_enum(cfg.integrator)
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
    blocks: Iterable[BlockLike],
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
        yaw = float(getattr(block, "yaw", 0.0))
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
    blocks: Iterable[BlockLike] = (),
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
    robot: RobotParams,
    blocks: Iterable[BlockLike] = (),
    ground: bool = True,
    base_position: Sequence[float] = (0.0, 0.0, 1.0),
    base_quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
) -> mujoco.MjModel:
    """Compiled MuJoCo model of the robot on the terrain.

    Args:
        robot: a full-body robot (with a ``[model]`` table).
        blocks: terrain blocks (see :func:`add_terrain`).
        ground: add a ground plane at z = 0.
        base_position: initial base position [m] (the free joint's ``qpos0``).
        base_quat: initial base orientation (w, x, y, z).

    Raises:
        RobotError: see :func:`build_robot_spec`; a compile failure.
    """
    start = time.perf_counter()
    spec = build_spec(robot, blocks, ground, base_position, base_quat)
    try:
        model = spec.compile()
    except ValueError as exc:
        raise RobotError(f"MuJoCo could not compile the {robot.name} model: {exc}") from exc
    log.info(
        "MuJoCo model of %s: nq %d, nv %d, nu %d, %d bodies, %d geoms, built in %.2f s",
        robot.name,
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
