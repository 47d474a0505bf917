"""A full-body robot's description: the ``[model]`` table of ``robot.toml`` and its URDF.

The URDF comes from the installed ``example-robot-data`` package; a URDF
without sole links gets them (``[model.sole_links]``: a fixed link at an
offset from each ankle link) in the text both the MuJoCo model
(:mod:`fapa.sim.mjcf`) and the controller's Pinocchio model are built from.
The sole sites named here mark the centre of each sole rectangle.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco

from fapa.errors import RobotError
from fapa.robot import RobotParams

LEFT_SOLE_SITE = "left_sole"
RIGHT_SOLE_SITE = "right_sole"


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
        self_collision: regular expression on body names: the collision geoms of
            the bodies it matches touch each other and the terrain, those of the
            others only the terrain (None: every body touches every other).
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
    self_collision: str | None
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
    if integrator_enum(integrator) is None:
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
        self_collision=_pattern(table.get("self_collision"), f"{where} self_collision"),
        servos=servos,
        posture=posture,
    )


def _pattern(value: Any, where: str) -> str | None:
    """A regular expression of robot.toml, checked (None when absent)."""
    if value is None:
        return None
    try:
        re.compile(str(value))
    except re.error as exc:
        raise RobotError(f"{where}: not a regular expression ({exc})") from exc
    return str(value)


def _sole_links(table: Any) -> SoleLinks | None:
    if table is None:
        return None
    offset = tuple(float(v) for v in table["offset"])
    if len(offset) != 3:
        raise ValueError(f"sole_links.offset must be [x, y, z], got {table['offset']!r}")
    x, y, z = offset
    return SoleLinks(str(table["left_parent"]), str(table["right_parent"]), (x, y, z))


_INTEGRATORS = ("euler", "rk4", "implicit", "implicitfast")


def integrator_enum(name: str) -> mujoco.mjtIntegrator | None:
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
