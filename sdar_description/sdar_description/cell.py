"""The dual-UR5e cell, loaded once from ``config/cell.yaml`` and validated.

Everything that describes the cell — bases, UR5e DH parameters and joint origins
(nominal or calibrated), limits, the 2F-85 gripper and its linkage, meshes,
collision primitives, table, workspace, named configurations — comes from here;
the URDF, the MJCF, the planner and the plan checker are derived from it.

Link names are ur_description's (``base_link_inertia``, ``shoulder_link`` …
``wrist_3_link``) and robotiq_description's, without the arm's tf_prefix. Every
collision primitive is given in the frame of the link it is listed under.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from .tabletop import TabletopLimits, get_key, limits_from_cell, load_cell_yaml

# ur_description's moving links, one per joint, and the joint-origin keys of a
# ur_calibration kinematics file (``default_kinematics.yaml``) in the same order.
LINK_NAMES = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
KINEMATICS_KEYS = ("shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3")
ARM_LINKS = ("base_link_inertia", *LINK_NAMES)
_ORIGIN_KEYS = ("x", "y", "z", "roll", "pitch", "yaw")


def _array(
    tree: Mapping[str, Any], dotted: str, shape: tuple[int, ...], *, positive: bool = False
) -> npt.NDArray[np.float64]:
    value = get_key(tree, dotted)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"cell description: '{dotted}' must be numbers, got {value!r}") from None
    if arr.shape != shape:
        raise ValueError(f"cell description: '{dotted}' must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"cell description: '{dotted}' has non-finite values")
    if positive and np.any(arr <= 0):
        raise ValueError(f"cell description: '{dotted}' must be positive, got {arr.tolist()}")
    return arr


def rpy_matrix(rpy: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Rotation matrix of roll-pitch-yaw angles [rad] (URDF convention: R = Rz Ry Rx)."""
    r, p, y = np.asarray(rpy, dtype=float)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def transform(xyz: npt.ArrayLike, rpy: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Homogeneous transform (4, 4) from a translation [m] and roll-pitch-yaw [rad]."""
    t = np.eye(4)
    t[:3, :3] = rpy_matrix(rpy)
    t[:3, 3] = np.asarray(xyz, dtype=float)
    return t


def matrix_rpy(r: npt.ArrayLike) -> tuple[float, float, float]:
    """Roll-pitch-yaw [rad] (URDF convention) of a rotation matrix (3, 3)."""
    r = np.asarray(r, dtype=float)
    pitch = -math.asin(max(-1.0, min(1.0, r[2, 0])))
    if abs(r[2, 0]) < 1.0 - 1e-12:
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = math.atan2(-r[0, 1], r[1, 1])
    return roll, pitch, yaw


def _f3(v: Any) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def nominal_origins(
    d: npt.ArrayLike, a: npt.ArrayLike, alpha: npt.ArrayLike
) -> npt.NDArray[np.float64]:
    """Joint origins (6, 4, 4) of the standard DH chain in ur_description's convention.

    Joint i's origin is the previous joint's DH offset Tx(a) Rx(alpha) followed by
    Tz(d_i); with it, ``tool0`` (= ``wrist_3_link``'s frame, see :mod:`kinematic_tree`)
    is the DH flange. For the UR5e this reproduces ur_description's
    ``default_kinematics.yaml`` to 1e-9.
    """
    d, a, alpha = (np.asarray(v, dtype=float) for v in (d, a, alpha))
    out = np.zeros((6, 4, 4))
    for i in range(6):
        t = np.eye(4)
        if i > 0:
            t = transform((a[i - 1], 0.0, 0.0), (alpha[i - 1], 0.0, 0.0))
        out[i] = t @ transform((0.0, 0.0, d[i]), (0.0, 0.0, 0.0))
    return out


def load_kinematics(path: Path) -> npt.NDArray[np.float64]:
    """Joint origins (6, 4, 4) from a ur_calibration kinematics YAML.

    The format of ur_description's ``config/ur5e/default_kinematics.yaml``: under
    ``kinematics``, one entry per joint (shoulder, upper_arm, forearm, wrist_1, wrist_2,
    wrist_3) with x, y, z [m] and roll, pitch, yaw [rad].

    Raises:
        ValueError: a missing file, joint or value, or a non-finite value — naming the
            file, the joint and the value.
    """
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"calibration file {path} does not exist") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ValueError(f"calibration file {path} is not readable YAML: {err}") from None
    kin = data.get("kinematics") if isinstance(data, dict) else None
    if not isinstance(kin, dict):
        raise ValueError(f"calibration file {path}: missing the 'kinematics' mapping")
    out = np.zeros((6, 4, 4))
    for i, joint in enumerate(KINEMATICS_KEYS):
        entry = kin.get(joint)
        if not isinstance(entry, dict):
            raise ValueError(f"calibration file {path}: joint '{joint}' is missing")
        values = []
        for key in _ORIGIN_KEYS:
            value = entry.get(key)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
            ):
                raise ValueError(
                    f"calibration file {path}: joint '{joint}' {key} must be a finite "
                    f"number, got {value!r}"
                )
            values.append(float(value))
        out[i] = transform(values[:3], values[3:])
    return out


@dataclass(frozen=True)
class ArmLimits:
    """Per-joint limits of one arm (6,) each: [rad], [rad/s], [rad/s²], [rad/s³].

    ``position_min/max`` are the controller's; ``planning_min/max`` the subset the
    planners search (e.g. ±π on the elbow, the shoulder lift kept above the table).
    """

    position_min: npt.NDArray[np.float64]
    position_max: npt.NDArray[np.float64]
    planning_min: npt.NDArray[np.float64]
    planning_max: npt.NDArray[np.float64]
    velocity: npt.NDArray[np.float64]
    acceleration: npt.NDArray[np.float64]
    jerk: npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class MeshRef:
    """A manufacturer's mesh of a link.

    ``file`` is relative to the mesh directory; ``xyz`` [m] and ``rpy`` [rad] place the
    mesh in the link's frame.
    """

    file: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]

    @property
    def transform(self) -> npt.NDArray[np.float64]:
        """Pose (4, 4) of the mesh in the link frame."""
        return transform(self.xyz, self.rpy)


@dataclass(frozen=True, slots=True)
class LinkageLink:
    """One link of the gripper linkage.

    It turns about ``axis`` (its own frame) by ``mimic`` × the knuckle angle; ``xyz`` [m]
    places it in ``parent`` at angle 0. A zero axis is a fixed link.
    """

    name: str
    parent: str
    xyz: tuple[float, float, float]
    axis: tuple[float, float, float]
    mimic: float


@dataclass(frozen=True)
class Gripper:
    """The Robotiq 2F-85 on each flange. Lengths [m], angles [rad], mass [kg].

    ``raw`` is the parsed ``gripper`` mapping of the cell file (the linkage model in
    :mod:`sdar_description.gripper` works on it directly).
    """

    model: str
    max_opening: float
    finger_clearance: float
    tcp_offset: npt.NDArray[np.float64]
    mass: float
    joint_suffix: str
    joint_range: tuple[float, float]
    max_speed: float
    mount: npt.NDArray[np.float64]  # (4, 4) ur_to_robotiq_link in tool0
    base_offset: npt.NDArray[np.float64]  # (3,) robotiq_85_base_link in ur_to_robotiq_link
    knuckle_max: float
    linkage: tuple[LinkageLink, ...]
    pad_size: tuple[float, float]  # width, length of each pad's contact face
    raw: Mapping[str, Any]

    def travel_time(self, opening_from: float, opening_to: float) -> float:
        """Time [s] the pads take from one opening [m] to another at full speed.

        Both pads move at ``max_speed``, so the opening changes at twice it (Robotiq's
        driver: ``gripper_max_speed`` 0.150 m/s of opening).
        """
        return abs(float(opening_to) - float(opening_from)) / (2.0 * self.max_speed)

    @property
    def links(self) -> tuple[str, ...]:
        """Every gripper link (unprefixed), coupling and base first."""
        return ("ur_to_robotiq_link", "robotiq_85_base_link", *(k.name for k in self.linkage))


@dataclass(frozen=True)
class ArmKinematics:
    """Joint origins of one arm in ur_description's convention.

    ``origins[i]`` (4, 4) places joint i's child link in its parent at q = 0; the joint
    then turns about its own z. ``calibrated`` is False for the nominal DH chain.
    """

    origins: npt.NDArray[np.float64]  # (6, 4, 4)
    calibrated: bool
    source: Path | None = None

    def as_calibration(self) -> dict[str, dict[str, float]]:
        """The origins as a ur_calibration ``kinematics`` mapping (x, y, z, roll, pitch, yaw)."""
        out = {}
        for i, joint in enumerate(KINEMATICS_KEYS):
            xyz, rpy = self.xyz_rpy(i)
            out[joint] = {k: round(v, 12) for k, v in zip(_ORIGIN_KEYS, (*xyz, *rpy), strict=True)}
        return out

    def xyz_rpy(self, i: int) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Joint i's origin as URDF xyz [m] and rpy [rad]."""
        t = self.origins[i]
        return _f3(t[:3, 3]), _f3(matrix_rpy(t[:3, :3]))


@dataclass(frozen=True)
class Cell:
    """The whole cell; see ``config/cell.yaml`` for the meaning of every field."""

    name: str
    arms: tuple[str, ...]
    bases: Mapping[str, npt.NDArray[np.float64]]
    base_xyz_rpy: Mapping[str, tuple[list[float], list[float]]]
    joint_suffixes: tuple[str, ...]
    dh_d: npt.NDArray[np.float64]
    dh_a: npt.NDArray[np.float64]
    dh_alpha: npt.NDArray[np.float64]
    limits: ArmLimits
    masses: npt.NDArray[np.float64]
    kinematics: Mapping[str, ArmKinematics]
    meshes: Mapping[str, MeshRef]
    # Per link (unprefixed): capsules (7,) [x0, y0, z0, x1, y1, z1, radius] and oriented
    # boxes (9,) [cx, cy, cz, roll, pitch, yaw, sx, sy, sz] in that link's frame [m, rad].
    collision: Mapping[str, tuple[npt.NDArray[np.float64], ...]]
    home: npt.NDArray[np.float64]
    retract: npt.NDArray[np.float64]
    gripper: Gripper
    table_size: npt.NDArray[np.float64]
    table_friction: float
    tabletop: TabletopLimits
    object_density: float
    object_friction: float
    approach_height: float
    lift_height: float
    grasp_depth: float
    source: Path | None = None
    mesh_dir: Path | None = None

    def joint_names(self, arm: str | None = None) -> list[str]:
        """Arm joint names with the tf_prefix, left then right (12), or one arm's (6)."""
        arms = self.arms if arm is None else (arm,)
        return [f"{a}_{s}" for a in arms for s in self.joint_suffixes]

    def gripper_joint_names(self) -> list[str]:
        """One finger joint name per arm."""
        return [f"{a}_{self.gripper.joint_suffix}" for a in self.arms]

    @property
    def home_q(self) -> npt.NDArray[np.float64]:
        """Home configuration (12,) [rad], left then right."""
        return np.concatenate([self.home, self.home])

    @property
    def retract_q(self) -> npt.NDArray[np.float64]:
        """Retract configuration (12,) [rad], left then right."""
        return np.concatenate([self.retract, self.retract])

    def planning_bounds(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Lower and upper planning bounds (12,) [rad]."""
        lo = np.concatenate([self.limits.planning_min] * 2)
        hi = np.concatenate([self.limits.planning_max] * 2)
        return lo, hi

    def summary(self) -> dict[str, Any]:
        """The ``cell`` block of a ``sdar-plan/1`` file."""
        return {
            "bases": {
                a: {"xyz": self.base_xyz_rpy[a][0], "rpy": self.base_xyz_rpy[a][1]}
                for a in self.arms
            },
            "tcp_offset": self.gripper.tcp_offset.tolist(),
            "workspace": {"x": list(self.tabletop.x_range), "y": list(self.tabletop.y_range)},
            # Joint origins in ur_calibration's format (nominal or calibrated), so that a
            # checker replays FK on the chain the plan was made for.
            "kinematics": {a: self.kinematics[a].as_calibration() for a in self.arms},
        }


def cell_from_dict(
    data: Mapping[str, Any], *, source: Path | None = None, mesh_dir: Path | None = None
) -> Cell:
    """Validate a parsed cell description; errors name the offending key."""
    arms = tuple(get_key(data, "arms.names"))
    if arms != ("left", "right"):
        raise ValueError(f"cell description: 'arms.names' must be [left, right], got {list(arms)}")
    bases, xyz_rpy = {}, {}
    for arm in arms:
        xyz = _array(data, f"arms.bases.{arm}.xyz", (3,))
        rpy = _array(data, f"arms.bases.{arm}.rpy", (3,))
        bases[arm] = transform(xyz, rpy)
        xyz_rpy[arm] = (xyz.tolist(), rpy.tolist())
    suffixes = tuple(get_key(data, "arms.joint_suffixes"))
    if len(suffixes) != 6 or not all(isinstance(s, str) and s for s in suffixes):
        raise ValueError("cell description: 'arms.joint_suffixes' must be six names")
    lim = "arms.limits"
    limits = ArmLimits(
        position_min=_array(data, f"{lim}.position_min", (6,)),
        position_max=_array(data, f"{lim}.position_max", (6,)),
        planning_min=_array(data, f"{lim}.planning_position_min", (6,)),
        planning_max=_array(data, f"{lim}.planning_position_max", (6,)),
        velocity=_array(data, f"{lim}.velocity", (6,), positive=True),
        acceleration=_array(data, f"{lim}.acceleration", (6,), positive=True),
        jerk=_array(data, f"{lim}.jerk", (6,), positive=True),
    )
    if np.any(limits.position_min >= limits.position_max):
        raise ValueError(f"cell description: '{lim}.position_min' must be below position_max")
    if (
        np.any(limits.planning_min < limits.position_min - 1e-9)
        or np.any(limits.planning_max > limits.position_max + 1e-9)
        or np.any(limits.planning_min >= limits.planning_max)
    ):
        raise ValueError(
            f"cell description: '{lim}.planning_position_min/max' must be a "
            "non-empty range inside position_min/max"
        )
    dh = tuple(_array(data, f"arms.dh.{k}", (6,)) for k in ("d", "a", "alpha"))
    kinematics = {}
    files = get_key(data, "arms.kinematics")
    if not isinstance(files, Mapping):
        raise ValueError("cell description: 'arms.kinematics' must map each arm to a file or ''")
    for arm in arms:
        name = files.get(arm, "")
        if not isinstance(name, str):
            raise ValueError(f"cell description: 'arms.kinematics.{arm}' must be a path or ''")
        if name:
            path = Path(name)
            if not path.is_absolute() and source is not None:
                path = source.parent / path
            kinematics[arm] = ArmKinematics(load_kinematics(path), True, path)
        else:
            kinematics[arm] = ArmKinematics(nominal_origins(*dh), False)
    meshes = {}
    for section, links in (("arms.meshes", ARM_LINKS), ("gripper.meshes", None)):
        tree = get_key(data, section)
        if not isinstance(tree, Mapping):
            raise ValueError(f"cell description: '{section}' must map link names to meshes")
        for link in links or tuple(tree):
            key = f"{section}.{link}"
            file = get_key(data, f"{key}.file")
            if not isinstance(file, str) or not file:
                raise ValueError(f"cell description: '{key}.file' must be a mesh path")
            meshes[link] = MeshRef(
                file, _f3(_array(data, f"{key}.xyz", (3,))), _f3(_array(data, f"{key}.rpy", (3,)))
            )
    collision = {}
    for section in ("arms.collision", "gripper.collision"):
        tree = get_key(data, section)
        if not isinstance(tree, Mapping):
            raise ValueError(f"cell description: '{section}' must map link names to primitives")
        for link, rows in tree.items():
            key = f"{section}.{link}"
            if not isinstance(rows, list) or not rows:
                raise ValueError(f"cell description: '{key}' must be a list of primitives")
            prims = []
            for k, row in enumerate(rows):
                n = len(row) if isinstance(row, list) else 0
                if n not in (7, 9):
                    raise ValueError(
                        f"cell description: '{key}[{k}]' must be a capsule (7 numbers) or a "
                        f"box (9 numbers), got {row!r}"
                    )
                prim = _array({"p": row}, "p", (n,))
                if (n == 7 and prim[6] <= 0) or (n == 9 and np.any(prim[6:] <= 0)):
                    raise ValueError(f"cell description: '{key}[{k}]' has a non-positive size")
                prims.append(prim)
            collision[str(link)] = prims
    for link in ARM_LINKS:
        if link not in collision:
            raise ValueError(f"cell description: 'arms.collision.{link}' is missing")
    g = "gripper"
    joint_range = _array(data, f"{g}.joint_range", (2,))
    linkage = []
    tree = get_key(data, f"{g}.linkage")
    if not isinstance(tree, Mapping):
        raise ValueError(f"cell description: '{g}.linkage' must map link names to joints")
    known = {"ur_to_robotiq_link", "robotiq_85_base_link"}
    for name in tree:
        key = f"{g}.linkage.{name}"
        parent = get_key(data, f"{key}.parent")
        if parent not in known:
            raise ValueError(
                f"cell description: '{key}.parent' names {parent!r}, not a link defined before it"
            )
        known.add(str(name))
        linkage.append(
            LinkageLink(
                str(name),
                str(parent),
                _f3(_array(data, f"{key}.xyz", (3,))),
                _f3(_array(data, f"{key}.axis", (3,))),
                float(_array(data, f"{key}.mimic", ())),
            )
        )
    pad_size = _array(data, f"{g}.pad.size", (2,), positive=True)
    gripper = Gripper(
        model=str(get_key(data, f"{g}.model")),
        max_opening=float(_array(data, f"{g}.max_opening", (), positive=True)),
        finger_clearance=float(_array(data, f"{g}.finger_clearance", ())),
        tcp_offset=_array(data, f"{g}.tcp_offset", (3,)),
        mass=float(_array(data, f"{g}.mass", (), positive=True)),
        joint_suffix=str(get_key(data, f"{g}.joint_suffix")),
        joint_range=(float(joint_range[0]), float(joint_range[1])),
        max_speed=float(_array(data, f"{g}.max_speed", (), positive=True)),
        mount=transform(_array(data, f"{g}.mount.xyz", (3,)), _array(data, f"{g}.mount.rpy", (3,))),
        base_offset=_array(data, f"{g}.base_offset", (3,)),
        knuckle_max=float(_array(data, f"{g}.knuckle_max", (), positive=True)),
        linkage=tuple(linkage),
        pad_size=(float(pad_size[0]), float(pad_size[1])),
        raw=get_key(data, g),
    )
    if abs(2 * gripper.joint_range[1] - gripper.max_opening) > 1e-6 or gripper.joint_range[0]:
        raise ValueError(
            "cell description: 'gripper.joint_range' must be [0, gripper.max_opening / 2] "
            "(pad travel from open to closed)"
        )
    for link in collision:
        if link not in ARM_LINKS and link not in gripper.links:
            raise ValueError(f"cell description: collision primitives for unknown link {link!r}")
    for link in meshes:
        if link not in ARM_LINKS and link not in gripper.links:
            raise ValueError(f"cell description: mesh for unknown link {link!r}")
    cell = Cell(
        name=str(data.get("name", "cell")),
        arms=arms,
        bases=bases,
        base_xyz_rpy=xyz_rpy,
        joint_suffixes=suffixes,
        dh_d=dh[0],
        dh_a=dh[1],
        dh_alpha=dh[2],
        limits=limits,
        masses=_array(data, "arms.masses", (6,), positive=True),
        kinematics=kinematics,
        meshes=meshes,
        collision={k: tuple(v) for k, v in collision.items()},
        home=_array(data, "arms.home", (6,)),
        retract=_array(data, "arms.retract", (6,)),
        gripper=gripper,
        table_size=_array(data, "table.size", (3,), positive=True),
        table_friction=float(_array(data, "table.friction", (), positive=True)),
        tabletop=limits_from_cell(data),
        object_density=float(_array(data, "objects.density", (), positive=True)),
        object_friction=float(_array(data, "objects.friction", (), positive=True)),
        approach_height=float(_array(data, "motion.approach_height", (), positive=True)),
        lift_height=float(_array(data, "motion.lift_height", (), positive=True)),
        grasp_depth=float(_array(data, "motion.grasp_depth", (), positive=True)),
        source=source,
        mesh_dir=mesh_dir,
    )
    reach = float(np.sum(np.abs(cell.dh_a)) + cell.dh_d[3] + cell.dh_d[5] + 0.2)
    ws = cell.tabletop
    for arm in arms:
        base = cell.bases[arm][:3, 3]
        far = max(math.hypot(x - base[0], y - base[1]) for x in ws.x_range for y in ws.y_range)
        if far > reach:
            raise ValueError(
                f"cell description: 'workspace' corner lies {far:.2f} m from the "
                f"{arm} base, beyond the arm's reach of {reach:.2f} m"
            )
    return cell


# Every mesh vertex must lie this deep inside its link's collision primitives [m].
ENCLOSURE_MARGIN = 0.003


def load_cell(
    path: str | Path, *, mesh_dir: str | Path | None = None, check_meshes: bool = True
) -> Cell:
    """Load and validate ``config/cell.yaml`` (or another cell file).

    Args:
        path: the cell file.
        mesh_dir: where the meshes it names live (default: the installed
            ``sdar_description`` meshes, see :func:`config_paths.mesh_dir`).
        check_meshes: prove that the collision primitives enclose every mesh with
            :data:`ENCLOSURE_MARGIN` to spare (the nodes always do; a few tens of ms).

    Raises:
        ValueError: an invalid cell file, a missing mesh, or primitives that do not
            enclose a link's mesh — one line naming the file, the link and the value.
    """
    path = Path(path)
    if mesh_dir is None:
        from .config_paths import mesh_dir as default_mesh_dir

        mesh_dir = default_mesh_dir()
    data = load_cell_yaml(path)
    cell = cell_from_dict(data, source=path, mesh_dir=Path(mesh_dir))
    if check_meshes:
        _check_meshes(path, data, Path(mesh_dir))
    return cell


_CHECKED: set[tuple[str, float, str]] = set()


def _check_meshes(path: Path, data: Mapping[str, Any], mesh_dir: Path) -> None:
    from .enclosure import check_enclosure

    key = (str(path.resolve()), path.stat().st_mtime, str(mesh_dir.resolve()))
    if key in _CHECKED:
        return
    try:
        found = check_enclosure(data, mesh_dir, margin=ENCLOSURE_MARGIN)
    except ValueError as err:
        text = str(err).removeprefix("cell description: ")
        raise ValueError(f"cell description {path}: {text}") from None
    if found:
        worst = max(found, key=lambda p: p.shortfall)
        more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
        raise ValueError(
            f"cell description {path}: the collision model does not enclose the hardware "
            f"with {1000 * ENCLOSURE_MARGIN:.0f} mm to spare: {worst}{more}"
        )
    _CHECKED.add(key)
