"""The robot layer: the arm's kinematics and dynamics, and the regressor, computed once here.

Every block that needs kinematics or the regressor calls this module; none copies its math.

* Kinematics are plant-backed: the end-effector position X = h(q), its Jacobian J(q) and
  J̇(q, q̇)b come from a MultibodyPlant parsed from the same URDF as the simulated plant (the
  controller's own model, as Drake's InverseDynamicsController keeps one).
* J̇(q, q̇)b for any b follows from Drake's bias acceleration β(v) = J̇(q, v)v by polarization,
  J̇(q, a)b = ¼[β(a + b) − β(a − b)], since J̇(q, a)b = ∂²h/∂q²[a, b] is symmetric in (a, b).
* The regressor Y(q, q̇, q̇r, q̈r) satisfies M(q)q̈r + C(q, q̇)q̇r + G(q) = YΘ (Property 2),
  with C the Christoffel-symbol matrix, for which Ṁ − 2C is skew (Property 1).
"""

from __future__ import annotations

import dataclasses as dc
import logging
import math
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any
from xml.etree import ElementTree

import numpy as np
import pydrake.symbolic as sym
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, RotationalInertia

from satfault_drake.files import drake_assertion, not_allowed
from satfault_drake.ops import NUMERIC, NumericOps, SymbolicOps, variables
from satfault_drake.scenario import MODELS_DIR, PACKAGE_PREFIX, RobotConfig, ScenarioError

if TYPE_CHECKING:
    from satfault_drake.rnea_symbolic import StagedNewtonEuler


def urdf_path(urdf: str) -> Path:
    """The file behind a scenario's URDF entry (a package URL of this package or a path)."""
    if urdf.startswith(PACKAGE_PREFIX):
        return MODELS_DIR.parent / urdf[len(PACKAGE_PREFIX) :]
    return Path(urdf)


_INERTIA_ATTRIBUTES = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
# The children of a <joint> that a locked (fixed) joint no longer has.
_MOTION_TAGS = ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration")
# The joint types a lock welds (one position each).
LOCKABLE = ("revolute", "continuous", "prismatic")


@dc.dataclass
class PreparedUrdf:
    """The URDF as the arm is parsed from it (:func:`prepare_urdf`).

    ``content`` is the text parsed: the file's own bytes when nothing had to change
    (``as_file``: the file itself is parsed, so Drake's messages name it), else the text with
    the collision geometry left out, the locked joints welded and the masses scaled.
    ``packages`` are the packages found for its ``package://`` URIs (name -> folder) and
    ``notes`` say, one phrase each, what was mapped, ignored or locked.
    """

    path: Path
    content: bytes
    as_file: bool
    packages: dict[str, str]
    notes: list[str]


def _package_name(xml: Path) -> str | None:
    try:
        name = ElementTree.parse(xml).getroot().findtext("name")
    except (ElementTree.ParseError, OSError):
        return None
    return name.strip() if name and name.strip() else None


def upstream_packages(folder: Path) -> dict[str, str]:
    """The package.xml files in ``folder`` and each folder above it, by package name.

    As Drake's ``PackageMap::PopulateUpstreamToDirectory``: the nearest package of a name wins.
    """
    found: dict[str, str] = {}
    for here in (folder, *folder.parents):
        xml = here / "package.xml"
        if xml.is_file():
            name = _package_name(xml)
            if name is not None and name not in found:
                found[name] = str(here)
    return found


def _mapped_folder(name: str, rests: list[str], folder: Path) -> Path | None:
    """The folder a URI's package ``name`` stands for, when no package.xml names it: the
    nearest folder above the URDF named ``name``, else the nearest one holding every path
    the URIs give after the name."""
    above = (folder, *folder.parents)
    for here in above:
        if here.name == name and here.is_dir():
            return here
    for here in above:
        if rests and all((here / rest).exists() for rest in rests):
            return here
    return None


def _known_packages(config: RobotConfig) -> set[str]:
    names = {"satfault_drake", "drake", "drake_models"}
    for folder in config.package_paths:
        name = _package_name(Path(folder) / "package.xml")
        if name:
            names.add(name)
    return names


def _origin(element: ElementTree.Element) -> RigidTransform:
    origin = element.find("origin")
    xyz = [0.0, 0.0, 0.0] if origin is None else _floats(origin.get("xyz"), 3)
    rpy = [0.0, 0.0, 0.0] if origin is None else _floats(origin.get("rpy"), 3)
    return RigidTransform(RollPitchYaw(rpy), xyz)


def _floats(text: str | None, size: int) -> list[float]:
    if not text:
        return [0.0] * size
    values = [float(x) for x in text.split()]
    if len(values) != size:
        raise ValueError(text)
    return values


def _lock(joint: ElementTree.Element, value: float, field: str) -> None:
    """Turns ``joint`` into a fixed joint at ``value`` [rad or m]: its origin then carries the
    motion of the joint at that position (a rotation about, or a shift along, its axis)."""
    kind = joint.get("type", "")
    name = joint.get("name", "")
    if kind not in LOCKABLE:
        raise ScenarioError(
            not_allowed(
                field,
                value,
                f"joint {name!r} is {kind!r}; a lock welds a revolute, "
                "continuous or prismatic joint",
            )
        )
    if not math.isfinite(value):
        raise ScenarioError(not_allowed(field, value, "a finite position [rad or m]"))
    limit = joint.find("limit")
    if kind != "continuous" and limit is not None:
        lower = float(limit.get("lower", "-inf") or "-inf")
        upper = float(limit.get("upper", "inf") or "inf")
        if lower < upper and not lower - 1e-12 <= value <= upper + 1e-12:
            raise ScenarioError(
                not_allowed(field, value, f"within joint {name!r}'s limits [{lower:g}, {upper:g}]")
            )
    element = joint.find("axis")
    text = element.get("xyz") if element is not None else None
    axis = np.array(_floats(text or "1 0 0", 3))
    if not np.linalg.norm(axis) > 0:
        raise ValueError(f"joint {name!r} has axis {text!r}")
    axis = axis / np.linalg.norm(axis)
    if kind == "prismatic":
        motion = RigidTransform(axis * value)
    else:
        from pydrake.common.eigen_geometry import AngleAxis

        motion = RigidTransform(RotationMatrix(AngleAxis(value, axis)), np.zeros(3))
    X = _origin(joint) @ motion
    for tag in _MOTION_TAGS + ("origin",):
        for child in joint.findall(tag):
            joint.remove(child)
    rpy = RollPitchYaw(X.rotation()).vector()
    origin = ElementTree.Element(
        "origin",
        xyz=" ".join(repr(float(x)) for x in X.translation()),
        rpy=" ".join(repr(float(x)) for x in rpy),
    )
    joint.insert(0, origin)
    joint.set("type", "fixed")


def _apply_locks(root: ElementTree.Element, config: RobotConfig) -> list[str]:
    joints = {j.get("name", ""): j for j in root.iter("joint") if j.get("type") is not None}
    locked = []
    for name, value in config.lock_joints.items():
        field = f"robot.lock_joints.{name}"
        if name not in joints:
            movable = [n for n, j in joints.items() if j.get("type") in LOCKABLE]
            shown = ", ".join(movable[:12]) + (" ..." if len(movable) > 12 else "")
            raise ScenarioError(not_allowed(field, value, f"no such joint; the URDF's: {shown}"))
        _lock(joints[name], float(value), field)
        locked.append(f"{name} = {float(value):g}")
    for transmission in list(root.iter("transmission")):
        names = {j.get("name") for j in transmission.iter("joint")}
        if names & set(config.lock_joints):
            root.remove(transmission)
    for name, joint in joints.items():
        mimic = joint.find("mimic")
        if joint.get("type") == "fixed" or mimic is None:
            continue
        leader = mimic.get("joint", "")
        both = [name] if leader in config.lock_joints else [leader, name]
        fix = ", ".join(f"{n}: VALUE" for n in both)
        flags = " ".join(f"--lock {n}=VALUE" for n in both)
        raise ScenarioError(
            f"robot.lock_joints: joint {name!r} is a <mimic> of {leader!r} and is not locked "
            "(a coupling the controller's model has not); weld it at a position: "
            f"robot.lock_joints: {{{fix}}} (satfault init {flags})"
        )
    return locked


def prepare_urdf(config: RobotConfig) -> PreparedUrdf:
    """The URDF of ``config`` ready to parse, with what was found and changed.

    * The packages of its ``package://`` URIs: package.xml files in the URDF's folder and the
      folders above it (:func:`upstream_packages`), then, for a name no package.xml gives, a
      folder above the URDF of that name (or holding the URIs' paths).
    * Its ``<collision>`` elements are left out (the controller uses no contact), so any mesh
      format a collision names (STL, DAE...) loads.
    * ``robot.lock_joints`` welds each named joint at its position; a ``<mimic>`` joint left
      unlocked is refused.
    * ``robot.mass_scale`` scales every ``<mass>`` and ``<inertia>``.

    When the text changes, relative mesh paths become absolute ``file://`` URIs (the text is
    parsed from a string, which has no directory of its own).

    Raises:
        ScenarioError: a missing file, a bad ``mass_scale``, a lock that does not fit the
            URDF, or a ``<mimic>`` joint left unlocked.
    """
    path = urdf_path(config.urdf)
    if not path.is_file():
        raise ScenarioError(f"robot.urdf: {config.urdf!r} is not allowed; no such file")
    data = path.read_bytes()
    scale = config.mass_scale
    if not (scale > 0 and math.isfinite(scale)):
        raise ScenarioError(
            f"robot.mass_scale: {scale!r} is not allowed; must be a positive number "
            "(1 keeps the URDF's masses)"
        )
    try:
        root = ElementTree.fromstring(data)
    except ElementTree.ParseError as e:
        if scale != 1.0 or config.lock_joints:
            raise ScenarioError(f"robot.urdf: {config.urdf!r} does not load ({e})") from None
        return PreparedUrdf(path, data, True, {}, [])  # Drake's parser names the error
    notes: list[str] = []
    changed = False
    collisions = 0
    for link in root.iter("link"):
        for collision in link.findall("collision"):
            link.remove(collision)
            collisions += 1
    if collisions:
        changed = True
        notes.append(
            f"{collisions} <collision> element(s) ignored (the controller uses no contact)"
        )
    try:
        locked = _apply_locks(root, config)
    except ScenarioError:
        raise
    except ValueError as e:  # an origin or axis that is not numbers
        raise ScenarioError(f"robot.urdf: {config.urdf!r} does not load ({e})") from None
    if locked:
        changed = True
        notes.append(f"joint(s) locked: {', '.join(locked)}")
    if scale != 1.0:
        changed = True
        for inertial in root.iter("inertial"):
            for mass in inertial.iter("mass"):
                mass.set("value", repr(scale * float(mass.get("value", "0"))))
            for inertia in inertial.iter("inertia"):
                for key in _INERTIA_ATTRIBUTES:
                    if key in inertia.attrib:
                        inertia.set(key, repr(scale * float(inertia.get(key))))
    packages = upstream_packages(path.parent.resolve())
    known = _known_packages(config) | set(packages)
    wanted: dict[str, list[str]] = {}
    for element in root.iter():
        uri = element.get("filename", "")
        if uri.startswith("package://"):
            name, _, rest = uri[len("package://") :].partition("/")
            if name and name not in known:
                wanted.setdefault(name, []).append(rest)
    for name, rests in wanted.items():
        folder = _mapped_folder(name, rests, path.parent.resolve())
        if folder is not None:
            packages[name] = str(folder)
            notes.append(f"package {name!r} mapped to {folder} (no package.xml names it)")
    if not changed:
        return PreparedUrdf(path, data, True, packages, notes)
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name and "://" not in name and not Path(name).is_absolute():
            mesh.set("filename", (path.parent / name).resolve().as_uri())
    return PreparedUrdf(path, ElementTree.tostring(root, encoding="utf-8"), False, packages, notes)


def urdf_content(config: RobotConfig) -> bytes:
    """The URDF the arm is parsed from (:func:`prepare_urdf`): the file's bytes when nothing
    changes, else the text with its collisions left out, its locked joints welded and its
    masses scaled by ``mass_scale``."""
    return prepare_urdf(config).content


def urdf_notes(config: RobotConfig) -> str:
    """One line saying what loading the URDF mapped, ignored or locked ("" for nothing)."""
    notes = prepare_urdf(config).notes
    return f"robot.urdf: {'; '.join(notes)}" if notes else ""


def _number(text: str | None) -> float:
    try:
        return float(text or "0")
    except ValueError:
        return math.nan


def _refuse_unphysical(config: RobotConfig, content: bytes) -> None:
    """Refuses what Drake would take with a warning, or fail on only when the run starts: a
    link's mass negative or not a finite number, a rotational inertia that is not physically
    valid (a principal moment < 0, or one above the sum of the other two). (An unlocked mimic
    joint is refused by :func:`prepare_urdf`, which names the lock that fixes it.)"""
    try:
        root = ElementTree.fromstring(content)
    except ElementTree.ParseError:
        return  # Drake's parser names the error
    refused = f"robot.urdf: {config.urdf!r} is not allowed"
    for link in root.iter("link"):
        for mass in link.iter("mass"):
            text = mass.get("value", "0")
            value = _number(text)
            if not (value >= 0 and math.isfinite(value)):
                raise ScenarioError(
                    f"{refused}; link {link.get('name')!r} has mass {text[:40]!r} (a link's mass "
                    "must be a finite number >= 0 kg)"
                )
        for inertia in link.iter("inertia"):
            given = ", ".join(f"{k}={(inertia.get(k) or '0')[:20]}" for k in _INERTIA_ATTRIBUTES)
            order = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")  # RotationalInertia's arguments
            moments = [_number(inertia.get(k)) for k in order]
            valid = all(math.isfinite(x) for x in moments)
            if not (valid and RotationalInertia(*moments).CouldBePhysicallyValid()):
                raise ScenarioError(
                    f"{refused}; link {link.get('name')!r} has the inertia {given}, which is not "
                    "physically valid (allowed: finite entries whose principal moments are >= 0 "
                    "and each at most the sum of the other two)"
                )


ACTUATE = ("transmissions", "all_joints")


def _effort_limits_in_urdf(content: bytes) -> dict[str, float]:
    """Each joint's <limit effort> in the URDF text, by joint name (joints without one left out)."""
    try:
        root = ElementTree.fromstring(content)
    except ElementTree.ParseError:
        return {}
    out = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if limit is not None and limit.get("effort") is not None:
            try:
                effort = float(limit.get("effort"))
            except ValueError:
                continue
            if effort > 0 and math.isfinite(effort):
                out[joint.get("name", "")] = effort
    return out


def _base_pose(config: RobotConfig) -> RigidTransform:
    pose = list(config.base_pose)
    if len(pose) not in (0, 3, 6) or not all(math.isfinite(x) for x in pose):
        raise ScenarioError(
            f"robot.base_pose: {pose!r} is not allowed; [], [x, y, z] or "
            "[x, y, z, roll, pitch, yaw] in m and rad, finite"
        )
    if pose and not config.base_link:
        raise ScenarioError(
            f"robot.base_pose: {pose!r} is not allowed; it places robot.base_link, which is empty"
        )
    xyz = pose[:3] if pose else [0.0, 0.0, 0.0]
    rpy = pose[3:] if len(pose) == 6 else [0.0, 0.0, 0.0]
    return RigidTransform(RollPitchYaw(rpy), xyz)


def _add_packages(parser: Parser, config: RobotConfig) -> None:
    for folder in config.package_paths:
        path = Path(folder)
        if not (path / "package.xml").is_file():
            what = (
                "no package.xml in it (a ROS package folder)" if path.is_dir() else "no such folder"
            )
            raise ScenarioError(f"robot.package_paths: {folder!r} is not allowed; {what}")
        try:
            parser.package_map().AddPackageXml(str(path / "package.xml"))
        except Exception as e:
            raise ScenarioError(
                f"robot.package_paths: {folder!r} is not allowed; {str(e).splitlines()[0]}"
            ) from None


class _OnceEach(logging.Filter):
    """Drake's parse warnings (its ``drake`` logger) while a URDF is parsed, each printed once.

    A warning Drake repeats for each joint or line ("The tag 'safety_controller' ... will be
    ignored") is printed the first time, with how many times it was given, and not again when
    the same URDF is parsed again (the controller's model, the simulated plant, the replay).
    """

    _seen: set[tuple[str, str]] = set()
    _LOCATION = re.compile(r"^\S+?:\d+: (warning|error): ")

    def __init__(self, source: str) -> None:
        super().__init__()
        self.source = source
        self.held: dict[str, int] = {}

    def filter(self, record: logging.LogRecord) -> bool:
        text = self._LOCATION.sub("", record.getMessage())
        self.held[text] = self.held.get(text, 0) + 1
        return False

    def __enter__(self) -> _OnceEach:
        logging.getLogger("drake").addFilter(self)
        return self

    def __exit__(self, *exc: object) -> None:
        logger = logging.getLogger("drake")
        logger.removeFilter(self)
        for text, count in self.held.items():
            if (self.source, text) in self._seen:
                continue
            self._seen.add((self.source, text))
            times = f" ({count} times)" if count > 1 else ""
            logger.warning(f"{self.source}: {text}{times}")


def add_robot(plant: MultibodyPlant, config: RobotConfig) -> None:
    """Parses the scenario's URDF into ``plant``, then welds ``robot.base_link`` and adds the
    actuators of ``robot.actuate: all_joints`` (before the plant is finalized).

    The URDF is taken as :func:`prepare_urdf` gives it: its packages found, its collision
    geometry left out, its locked joints welded. Drake's parse warnings are printed once each
    in a process (:class:`_OnceEach`), however many plants are parsed from the URDF.

    Raises:
        ScenarioError: the URDF does not load, or ``robot`` fields that do not fit it.
    """
    prepared = prepare_urdf(config)  # refuses a missing file, a bad mass_scale or lock
    content = prepared.content
    _refuse_unphysical(config, content)
    X_WB = _base_pose(config)
    if config.actuate not in ACTUATE:
        raise ScenarioError(
            f"robot.actuate: {config.actuate!r} is not allowed; allowed: {', '.join(ACTUATE)}"
        )
    parser = Parser(plant)
    parser.package_map().Add("satfault_drake", str(MODELS_DIR.parent))
    _add_packages(parser, config)
    package_map = parser.package_map()
    for name, folder in prepared.packages.items():
        if not package_map.Contains(name):
            package_map.Add(name, folder)
    try:
        with _OnceEach(str(prepared.path)):
            if prepared.as_file:
                models = parser.AddModels(str(prepared.path))  # Drake's messages name it
            else:
                models = parser.AddModelsFromString(content.decode("utf-8"), "urdf")
    except Exception as e:
        raise ScenarioError(
            f"robot.urdf: {config.urdf!r} does not load ({str(e).splitlines()[0]})"
        ) from None
    joints = [plant.get_joint(i) for i in plant.GetJointIndices()]
    if plant.time_step() > 0 and not config.enforce_joint_limits:
        # A discrete plant holds the joints within their URDF limits: only when asked.
        for joint in joints:
            if joint.num_positions() > 0:
                size = joint.num_positions()
                joint.set_position_limits(np.full(size, -np.inf), np.full(size, np.inf))
    if config.base_link:
        if not any(plant.HasBodyNamed(config.base_link, m) for m in models):
            raise ScenarioError(
                f"robot.base_link: {config.base_link!r} is not allowed; no such link in the URDF"
            )
        body = plant.GetBodyByName(config.base_link, models[0])
        parent = [j for j in joints if j.child_body().index() == body.index()]
        if parent:
            raise ScenarioError(
                f"robot.base_link: {config.base_link!r} is not allowed; the URDF already "
                f"attaches it by joint {parent[0].name()!r} (only a free root link is welded)"
            )
        plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WB)
    if config.actuate == "all_joints":
        if plant.num_actuators() > 0:
            raise ScenarioError(
                "robot.actuate: 'all_joints' is not allowed; the URDF has "
                f"{plant.num_actuators()} transmission(s) (actuate: transmissions uses them)"
            )
        efforts = _effort_limits_in_urdf(content)
        inbound = {j.child_body().index(): j for j in joints}

        def depth(j: object) -> int:  # joints from the root: the order of the velocities
            k, body = 0, j.parent_body().index()
            while body in inbound:
                k, body = k + 1, inbound[body].parent_body().index()
            return k

        for j in sorted(joints, key=lambda j: (depth(j), int(j.index()))):
            if j.num_velocities() == 1:
                plant.AddJointActuator(f"{j.name()}_actuator", j, efforts.get(j.name(), math.inf))


class Regressor:
    """Y(q, q̇, q̇r, q̈r) ∈ R^{n×w} with M q̈r + C(q, q̇) q̇r + G = YΘ, and the true Θ."""

    w: int
    theta_true: np.ndarray

    def __call__(
        self, q: np.ndarray, v: np.ndarray, qr_dot: np.ndarray, qr_ddot: np.ndarray
    ) -> np.ndarray:
        raise NotImplementedError


class TwoLinkRegressor(Regressor):
    """The hand-derived regressor of the paper's two-link vertical arm (PAPER.md section 2).

    Θ = [I1 + m1 lc1² + m2 l1², I2 + m2 lc2², m2 l1 lc2, m1 lc1 + m2 l1], link length l1 and g
    known. With c2 = cos q2, s2 = sin q2, c1 = cos q1, c12 = cos(q1 + q2), a = q̈r, b = q̇r:

        M = [[Θ1 + Θ2 + 2Θ3 c2, Θ2 + Θ3 c2], [Θ2 + Θ3 c2, Θ2]]
        C = Θ3 s2 [[−q̇2, −(q̇1 + q̇2)], [q̇1, 0]]        (Christoffel form)
        G = [Θ4 g c1 + Θ3 (g/l1) c12, Θ3 (g/l1) c12]
    """

    w = 4

    def __init__(self, plant: MultibodyPlant) -> None:
        if plant.num_positions() != 2 or plant.num_velocities() != 2:
            raise ScenarioError(
                "robot.regressor: 'analytic' is not allowed; it is the paper's two-link arm's and "
                f"this URDF has {plant.num_positions()} joints; use from_urdf"
            )
        bodies = _moving_bodies(plant)
        joint2 = _moving_joints(plant)[1]
        self.l1 = float(
            np.linalg.norm(joint2.frame_on_parent().GetFixedPoseInBodyFrame().translation())
        )
        self.g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
        params = []
        for body in bodies:
            inertia = body.default_spatial_inertia()
            com = inertia.get_com()
            about_com = inertia.Shift(com).CalcRotationalInertia().CopyToFullMatrix3()
            params.append((inertia.get_mass(), float(np.linalg.norm(com)), about_com[1, 1]))
        (m1, lc1, I1), (m2, lc2, I2) = params
        l1 = self.l1
        self.theta_true = np.array(
            [I1 + m1 * lc1**2 + m2 * l1**2, I2 + m2 * lc2**2, m2 * l1 * lc2, m1 * lc1 + m2 * l1]
        )
        self._g_over_l1 = self.g / l1

    def __call__(
        self, q: np.ndarray, v: np.ndarray, qr_dot: np.ndarray, qr_ddot: np.ndarray
    ) -> np.ndarray:
        c1 = np.cos(q[0])
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        c12 = np.cos(q[0] + q[1])
        a1, a2 = qr_ddot
        b1, b2 = qr_dot
        v1, v2 = v
        gc12 = self._g_over_l1 * c12
        return np.array(
            [
                [
                    a1,
                    a1 + a2,
                    c2 * (2 * a1 + a2) - s2 * (v2 * b1 + (v1 + v2) * b2) + gc12,
                    self.g * c1,
                ],
                [0.0, a1 + a2, c2 * a1 + s2 * v1 * b1 + gc12, 0.0],
            ]
        )


def reference_algebra(
    x: np.ndarray,
    J: np.ndarray,
    jdot_times: Callable[[np.ndarray], np.ndarray],
    jdot: Callable[[], np.ndarray],
    v: np.ndarray,
    xd: np.ndarray,
    xd_dot: np.ndarray,
    xd_ddot: np.ndarray,
    lam: np.ndarray,
    exact: bool,
    damping: float,
    ops: NumericOps = NUMERIC,
) -> dict[str, np.ndarray]:
    """The task-space reference from X = h(q), J and J̇ (see :meth:`RobotModel.reference`).

    ``jdot_times(b)`` is J̇b and ``jdot()`` the whole J̇; numbers or symbolic expressions, with
    ``ops`` to match, so the numeric and the C++ reference blocks share this one formula.
    """
    n, p = J.shape[1], J.shape[0]
    e = x - xd
    e_dot = J @ v - xd_dot
    u = xd_dot - lam * e
    u_dot = xd_ddot - lam * e_dot
    if n == p and damping == 0.0:
        J_inv = ops.inv(J)
        qr_dot = ops.share(J_inv @ u)
        if exact:
            u_dot = u_dot - jdot_times(qr_dot)
        qr_ddot = J_inv @ u_dot
    else:
        A = J @ J.T
        if damping > 0.0:
            A = A + damping**2 * np.eye(p)
        Ainv_u = ops.solve(A, np.column_stack([u, u_dot]))
        qr_dot = ops.share(J.T @ Ainv_u[:, 0])
        qr_ddot = J.T @ Ainv_u[:, 1]
        if exact:
            Jd = jdot()
            y = Ainv_u[:, 0]
            qr_ddot = qr_ddot + Jd.T @ y - J.T @ ops.solve(A, (Jd @ J.T + J @ Jd.T) @ y)
    return dict(x=x, J=J, e=e, e_dot=e_dot, qr_dot=qr_dot, qr_ddot=qr_ddot, s=v - qr_dot)


def condition_number(J: np.ndarray) -> float:
    """σ_max/σ_min of a matrix (its singular values); inf when σ_min = 0."""
    sv = np.linalg.svd(J, compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf


class UrdfRegressor(Regressor):
    """The regressor derived from the URDF (:mod:`satfault_drake.urdf_regressor`), cached on disk.

    ``info`` says whether it was read from the cache or built, and in how many seconds;
    ``names`` gives each base parameter as its lumped inertial parameters (m, m c, m G of each
    body, G the unit inertia about the body origin), ``length_power`` the power of metres in
    its unit (0 kg, 1 kg·m, 2 kg·m²).
    """

    symbolic = True

    def __init__(
        self, plant: MultibodyPlant, content: bytes, structural_zeros: bool = True
    ) -> None:
        from satfault_drake.urdf_regressor import RegressorBuildError, load_or_build

        field = "from_urdf" if structural_zeros else "from_urdf_full"
        try:
            self.data, self.info = load_or_build(plant, content, structural_zeros)
        except RegressorBuildError as e:
            raise ScenarioError(f"robot.regressor: {field!r} is not allowed; {e}") from None
        self.w = self.data.w
        self.theta_true = self.data.theta_true.copy()
        self.names = list(self.data.names)
        self.length_power = self.data.length_power.copy()

    def __call__(
        self, q: np.ndarray, v: np.ndarray, qr_dot: np.ndarray, qr_ddot: np.ndarray
    ) -> np.ndarray:
        from satfault_drake.urdf_regressor import evaluate

        return evaluate(self.data, q, v, qr_dot, qr_ddot)


class NewtonEulerRegressor(Regressor):
    """The regressor by recursive Newton–Euler (:mod:`satfault_drake.rnea_regressor`).

    Built in milliseconds for any number of joints; ``names`` and ``length_power`` as
    :class:`UrdfRegressor`'s (the parameters are each moving body's m, m c, I about its origin,
    with bodies welded to it lumped in). A call is numeric (numpy, the reference); the C++
    backends take its staged symbolic form, ``staged`` (:mod:`satfault_drake.rnea_symbolic`),
    through :class:`SymbolicArm`.
    """

    symbolic = True

    def __init__(self, plant: MultibodyPlant, structural_zeros: bool = True) -> None:
        import satfault_drake.rnea_regressor as ne
        from satfault_drake.rnea_symbolic import StagedNewtonEuler

        field = "from_urdf" if structural_zeros else "from_urdf_full"
        start = time.perf_counter()
        try:
            self.model = ne.NewtonEulerModel(plant)
            self.gravity = np.asarray(plant.gravity_field().gravity_vector(), dtype=float)
            self.data = ne.build(self.model, self.gravity, structural_zeros)
        except ne.NewtonEulerError as e:
            raise ScenarioError(f"robot.regressor: {field!r} is not allowed; {e}") from None
        self.build_s = time.perf_counter() - start
        self.w = self.data.w
        self.theta_true = self.data.theta_true.copy()
        self.names = list(self.data.names)
        self.length_power = self.data.length_power.copy()
        self._columns = self.data.columns
        self.staged = StagedNewtonEuler(self.model, self.gravity, self._columns)

    def __call__(
        self, q: np.ndarray, v: np.ndarray, qr_dot: np.ndarray, qr_ddot: np.ndarray
    ) -> np.ndarray:
        if np.asarray(q).dtype == object:  # (the C++ backends call `staged` with their ops)
            raise TypeError("NewtonEulerRegressor: numbers only; use .staged on expressions")
        return self.model.full(q, v, qr_dot, qr_ddot, self.gravity)[:, self._columns]


# The symbolic regressor (urdf_regressor.py) is kept up to this many joints: there it builds in
# 0.02-0.15 s and its monomials are compact expressions for the symbolic backend's C++ block;
# beyond, its build grows past minutes and the Newton–Euler regressor takes over.
SYMBOLIC_MAX_JOINTS = 3


def _random_states(n: int, count: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    rng = np.random.default_rng(seed)
    return [
        (rng.uniform(-np.pi, np.pi, n), rng.normal(size=n), rng.normal(size=n), rng.normal(size=n))
        for _ in range(count)
    ]


def _check_analytic(robot: RobotModel, config: RobotConfig) -> None:
    """Refuses the hand-derived regressor on a URDF whose dynamics it does not describe."""
    reg = robot.regressor
    for q, v, b, a in _random_states(robot.n, 5, 1):
        tau = robot.mass_matrix(q) @ a + robot.coriolis_times(q, v, b) + robot.gravity(q)
        if not np.allclose(reg(q, v, b, a) @ reg.theta_true, tau, rtol=1e-9, atol=1e-9):
            raise ScenarioError(
                f"robot.regressor: 'analytic' is not allowed for {config.urdf!r}; it is the "
                "hand-derived regressor of the paper's two-link arm (models/two_link.urdf) "
                "and does not fit this URDF's dynamics; use from_urdf"
            )


def parameter_map(
    to: Regressor, frm: Regressor, n: int, states: int = 50, seed: int = 2
) -> tuple[np.ndarray, float]:
    """P with Y_frm = Y_to P over random states, by least squares, and the relative residual.

    When both regressors span the same space (P square and invertible, residual at rounding
    level), the closed loop of ``frm`` with Θ̂(0) and Γ is the closed loop of ``to`` with
    Θ̂(0) ↦ P Θ̂(0) and Γ ↦ P Γ Pᵀ (Θ = P Θ_frm).
    """
    Yt, Yf = [], []
    for q, v, b, a in _random_states(n, states, seed):
        Yt.append(to(q, v, b, a))
        Yf.append(frm(q, v, b, a))
    A, B = np.vstack(Yt), np.vstack(Yf)
    P, *_ = np.linalg.lstsq(A, B, rcond=None)
    return P, float(np.linalg.norm(A @ P - B) / np.linalg.norm(B))


def _moving_joints(plant: MultibodyPlant) -> list:
    return [
        plant.get_joint(i)
        for i in plant.GetJointIndices()
        if plant.get_joint(i).num_velocities() > 0
    ]


def _moving_bodies(plant: MultibodyPlant) -> list:
    return [j.child_body() for j in _moving_joints(plant)]


class RobotModel:
    """The controller's model of the arm: kinematics, dynamics and the regressor.

    It owns a continuous MultibodyPlant parsed from the scenario's URDF and one context, so a
    call sets the state once and asks Drake for what it needs. Not thread-safe (one per diagram).
    """

    def __init__(self, config: RobotConfig) -> None:
        plant = MultibodyPlant(time_step=0.0)
        add_robot(plant, config)
        try:
            plant.Finalize()
        except RuntimeError as e:  # e.g. a closed kinematic loop
            what = "its joints form a closed kinematic loop" if "loop" in str(e) else str(e)
            raise ScenarioError(
                f"robot.urdf: {config.urdf!r} is not allowed; {what.splitlines()[0][:200]} "
                "(allowed: an open chain, each link with one parent joint)"
            ) from None
        self.plant = plant
        self.config = config
        # What loading the URDF mapped, ignored or locked, in one line ("" for nothing).
        self.notes = urdf_notes(config)
        self.n = plant.num_velocities()
        if plant.num_positions() != self.n:
            free = [plant.get_body(b).name() for b in plant.GetFloatingBaseBodies()]
            hint = f"; link {free[0]!r} is free: weld it with robot.base_link" if free else ""
            raise ScenarioError(
                f"robot.urdf: {config.urdf!r} is not allowed; only revolute and prismatic "
                f"joints (as many positions as velocities){hint}"
            )
        if plant.num_actuators() != self.n:
            raise ScenarioError(
                f"robot.urdf: {config.urdf!r} is not allowed; it has {plant.num_actuators()} "
                f"actuators for {self.n} joints (one transmission per joint is needed, or "
                "robot.actuate: all_joints)"
            )
        if not plant.HasFrameNamed(config.end_effector_frame):
            raise ScenarioError(
                f"robot.end_effector_frame: {config.end_effector_frame!r} is not allowed; "
                "no such frame in the URDF"
            )
        self._ee = plant.GetFrameByName(config.end_effector_frame)
        self._world = plant.world_frame()
        self._axes = np.array(config.task_axes, dtype=int)
        self.p = len(self._axes)
        self._context = plant.CreateDefaultContext()
        self._origin = np.zeros(3)
        self._sym: tuple | None = None
        if config.regressor == "analytic":
            self.regressor: Regressor = TwoLinkRegressor(plant)
            _check_analytic(self, config)
        elif config.regressor in ("from_urdf", "from_urdf_full"):
            zeros = config.regressor == "from_urdf"
            if self.n <= SYMBOLIC_MAX_JOINTS:
                self.regressor = UrdfRegressor(plant, urdf_content(config), structural_zeros=zeros)
            else:
                self.regressor = NewtonEulerRegressor(plant, structural_zeros=zeros)
        else:  # validated earlier
            raise ScenarioError(f"robot.regressor: {config.regressor!r} is not allowed")
        self.w = self.regressor.w
        self.theta_true = self.regressor.theta_true
        # The Newton–Euler arms' reference uses the same model's kinematics (one pose pass
        # shared with Y, J̇ in closed form instead of n polarized bias accelerations).
        self._fast = None
        if isinstance(self.regressor, NewtonEulerRegressor):
            model = self.regressor.model
            self._fast = (model, *model.point_on(self._ee))

    def check_backend(self, backend: Any) -> None:
        """Refuses a backend built of symbolic expressions (its ``expressions``; every one but
        ``python``) for an arm whose regressor has no symbolic form (every regressor of this
        package has one; a user's :class:`Regressor` may not).

        Args:
            backend: a :class:`~satfault_drake.systems.backends.Backend`.

        Raises:
            ScenarioError: the backend needs a symbolic regressor and the arm has none.
        """
        if backend.expressions and not getattr(self.regressor, "symbolic", True):
            raise ScenarioError(
                f"backend: {backend.name!r} is not allowed for this arm (n = {self.n} joints); "
                "its regressor is numeric: use backend: python"
            )

    def effort_limits(self, field: str = "actuator.u_max") -> list[float]:
        """Each joint's actuator effort limit from the URDF (<limit effort>), in joint order.

        Refused, naming ``field``, when a joint has none (Drake's limit is then infinite).
        """
        limits = [math.inf] * self.n
        for k in self.plant.GetJointActuatorIndices():
            actuator = self.plant.get_joint_actuator(k)
            limits[actuator.joint().velocity_start()] = float(actuator.effort_limit())
        missing = [
            self.plant.get_joint_actuator(k).joint().name()
            for k in self.plant.GetJointActuatorIndices()
            if not math.isfinite(self.plant.get_joint_actuator(k).effort_limit())
        ]
        if missing:
            raise ScenarioError(
                f"{field}: [] is not allowed; joint {missing[0]!r} has no <limit effort> in the "
                "URDF: give one limit per joint"
            )
        return limits

    def joint_limits(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Each joint's name and its URDF position limits (lower, upper), in joint order
        (±inf where the URDF gives none, as for a continuous joint)."""
        names = [""] * self.n
        for joint in _moving_joints(self.plant):
            names[joint.position_start()] = joint.name()
        lower = np.asarray(self.plant.GetPositionLowerLimits(), dtype=float)
        upper = np.asarray(self.plant.GetPositionUpperLimits(), dtype=float)
        return names, lower, upper

    # ---- kinematics ---------------------------------------------------------------------

    def _set_q(self, q: np.ndarray) -> None:
        """Raises ValueError for a q that is not finite (Drake's SystemExit, see files.py)."""
        try:
            self.plant.SetPositions(self._context, q)
        except SystemExit as e:
            if drake_assertion(e) is None:
                raise
            raise ValueError(f"q = {q!r}: not finite (Drake's SetPositions refuses it)") from None

    def _set_v(self, v: np.ndarray) -> None:
        try:
            self.plant.SetVelocities(self._context, v)
        except SystemExit as e:
            if drake_assertion(e) is None:
                raise
            raise ValueError(f"v = {v!r}: not finite (Drake's SetVelocities refuses it)") from None

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        """X = h(q): the end effector's task coordinates."""
        self._set_q(q)
        return self._h()

    def _h(self) -> np.ndarray:
        x = self.plant.CalcPointsPositions(self._context, self._ee, self._origin, self._world)
        return x[self._axes, 0]

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J(q) = ∂h/∂q, p×n."""
        self._set_q(q)
        return self._J()

    def _J(self) -> np.ndarray:
        J = self.plant.CalcJacobianTranslationalVelocity(
            self._context,
            JacobianWrtVariable.kV,
            self._ee,
            self._origin,
            self._world,
            self._world,
        )
        return J[self._axes]

    def _bias(self, v: np.ndarray) -> np.ndarray:
        self._set_v(v)
        a = self.plant.CalcBiasTranslationalAcceleration(
            self._context,
            JacobianWrtVariable.kV,
            self._ee,
            self._origin,
            self._world,
            self._world,
        )
        return a[self._axes, 0]

    def jdot_v(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """J̇(q, q̇) q̇ (Drake's bias acceleration of the end effector)."""
        self._set_q(q)
        return self._bias(v)

    def jdot_times(self, q: np.ndarray, v: np.ndarray, b: np.ndarray) -> np.ndarray:
        """J̇(q, q̇) b, by polarization of the bias acceleration."""
        self._set_q(q)
        return self._jdot_times(v, b)

    def _jdot_times(self, v: np.ndarray, b: np.ndarray) -> np.ndarray:
        return 0.25 * (self._bias(v + b) - self._bias(v - b))

    def jdot(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The full J̇(q, q̇), p×n, column by column by polarization."""
        self._set_q(q)
        return self._jdot(v)

    def _jdot(self, v: np.ndarray) -> np.ndarray:
        eye = np.eye(self.n)
        return np.column_stack([self._jdot_times(v, eye[:, j]) for j in range(self.n)])

    def reference(
        self,
        q: np.ndarray,
        v: np.ndarray,
        xd: np.ndarray,
        xd_dot: np.ndarray,
        xd_ddot: np.ndarray,
        lam: np.ndarray,
        exact: bool = True,
        damping: float = 0.0,
    ) -> dict[str, np.ndarray]:
        """The task-space reference of law (2): e, ė, q̇r, q̈r, s, with X and J.

        q̇r = J⁺(Ẋ^d − λe), s = q̇ − q̇r, J⁺ = J⁻¹ (n = p) or Jᵀ(JJᵀ)⁻¹ (n > p).
        q̈r: exact, d/dt q̇r = J⁺(Ẍ^d − λė) + J̇⁺(Ẋ^d − λe), with J̇⁺u = −J⁻¹J̇J⁻¹u for n = p and
        J̇⁺ = J̇ᵀA⁻¹ − Jᵀ A⁻¹(J̇Jᵀ + JJ̇ᵀ)A⁻¹, A = JJᵀ, for n > p; or the paper's J⁺(Ẍ^d − λė).
        With ``damping`` ρ > 0, J⁺ = Jᵀ(JJᵀ + ρ²I)⁻¹ for any n (damped least squares) and the
        same J̇⁺ with A = JJᵀ + ρ²I (ρ is constant, so Ȧ = J̇Jᵀ + JJ̇ᵀ still).
        """
        if self._fast is not None:
            model, body, point = self._fast
            x, J, Jd = model.kinematics(q, v, body, point)
            x, J, Jd = x[self._axes], J[self._axes], Jd[self._axes]
            return reference_algebra(
                x, J, lambda b: Jd @ b, lambda: Jd, v, xd, xd_dot, xd_ddot, lam, exact, damping
            )
        self._set_q(q)
        return reference_algebra(
            self._h(),
            self._J(),
            lambda b: self._jdot_times(v, b),
            lambda: self._jdot(v),
            v,
            xd,
            xd_dot,
            xd_ddot,
            lam,
            exact,
            damping,
        )

    # ---- symbolic forms (for the C++ blocks) ------------------------------------------

    def _symbolic(self) -> tuple:
        if self._sym is None:
            plant = self.plant.ToSymbolic()
            ee = plant.GetFrameByName(self.config.end_effector_frame)
            self._sym = (plant, plant.CreateDefaultContext(), ee, plant.world_frame())
        return self._sym

    def symbolic_kinematics(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
        """(h(q), J(q), J̇(q, q̇)) as expressions of the variables q and v.

        From the plant's symbolic form; J̇ = Σ_k ∂J/∂q_k q̇_k by symbolic differentiation.
        """
        plant, context, ee, world = self._symbolic()
        plant.SetPositions(context, [sym.Expression(a) for a in q])
        origin = np.zeros(3)
        h = plant.CalcPointsPositions(context, ee, origin, world)[self._axes, 0]
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, ee, origin, world, world
        )[self._axes]
        Jdot = np.array(
            [
                [
                    sum(J[i, j].Differentiate(q[k]) * v[k] for k in range(self.n))
                    for j in range(self.n)
                ]
                for i in range(self.p)
            ]
        )
        return h, J, Jdot

    def symbolic_mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) as expressions of the variables q."""
        plant, context, _, _ = self._symbolic()
        plant.SetPositions(context, [sym.Expression(a) for a in q])
        return plant.CalcMassMatrix(context)

    def jacobian_condition(self, q: np.ndarray) -> float:
        """cond J(q) = σ_max/σ_min of the p×n Jacobian; inf at a singular configuration."""
        return condition_number(self.jacobian(q))

    def inverse_kinematics(
        self, x: np.ndarray, q_guess: np.ndarray, *, tol: float = 1e-10, max_iterations: int = 100
    ) -> tuple[np.ndarray, float]:
        """A q with h(q) = x near ``q_guess`` (Newton steps with damped least squares).

        Returns (q, residual ‖h(q) − x‖); a residual above ``tol`` means x was not reached
        (out of reach, or across a singular configuration from the guess).
        """
        q = np.array(q_guess, dtype=float)
        best_q, best_r = q.copy(), np.inf
        mu2 = 1e-6
        for _ in range(max_iterations):
            r = x - self.ee_position(q)
            norm = float(np.linalg.norm(r))
            if norm < best_r:
                best_q, best_r = q.copy(), norm
            if norm <= tol:
                break
            J = self._J()
            step = J.T @ np.linalg.solve(J @ J.T + mu2 * np.eye(self.p), r)
            size = float(np.linalg.norm(step))
            if not math.isfinite(size):  # x too far for the arithmetic: not reached
                break
            if size > 0.5:  # at most 0.5 rad per step: stay on the guess's branch
                step *= 0.5 / size
            q = q + step
        return best_q, best_r

    # ---- dynamics -----------------------------------------------------------------------

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        self._set_q(q)
        return self.plant.CalcMassMatrix(self._context)

    def bias_term(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, v) v (Drake's bias term)."""
        self._set_q(q)
        self._set_v(v)
        return self.plant.CalcBiasTerm(self._context)

    def coriolis_times(self, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """C(q, a) b of the Christoffel form, by polarization of the bias term."""
        return 0.25 * (self.bias_term(q, a + b) - self.bias_term(q, a - b))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q), the gradient of the potential (minus Drake's generalized gravity force)."""
        self._set_q(q)
        return -self.plant.CalcGravityGeneralizedForces(self._context)

    def Y(
        self, q: np.ndarray, v: np.ndarray, qr_dot: np.ndarray, qr_ddot: np.ndarray
    ) -> np.ndarray:
        return self.regressor(q, v, qr_dot, qr_ddot)


class NumericArm:
    """The robot's math as the blocks' equations call it on numbers (the Python blocks)."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot

    def reference(self, q: np.ndarray, v: np.ndarray, *args: object) -> dict[str, np.ndarray]:
        """:meth:`RobotModel.reference` (xd, xd_dot, xd_ddot, lam, exact, damping follow)."""
        return self.robot.reference(q, v, *args)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        return self.robot.mass_matrix(q)

    def Y(
        self, q: np.ndarray, v: np.ndarray, qr_dot: np.ndarray, qr_ddot: np.ndarray
    ) -> np.ndarray:
        return self.robot.Y(q, v, qr_dot, qr_ddot)


class SymbolicArm(NumericArm):
    """The same on expressions of a block's input variables (the C++ blocks): the plant's
    symbolic kinematics, h, J and J̇ evaluated once per evaluation (``ops.share``)."""

    def __init__(self, robot: RobotModel, ops: SymbolicOps) -> None:
        super().__init__(robot)
        self.ops = ops

    def reference(self, q: np.ndarray, v: np.ndarray, *args: object) -> dict[str, np.ndarray]:
        staged = self._staged()
        if staged is not None:  # the Newton–Euler arms: staged per link from its poses
            _, body, point = self.robot._fast
            x, J, Jdot = staged.kinematics(self.ops, q, v, body, point)
            axes = self.robot._axes
            h, J, Jdot = x[axes], J[axes], Jdot[axes]
        else:
            kinematics = self.robot.symbolic_kinematics(variables(q), variables(v))
            h, J, Jdot = (self.ops.share(a) for a in kinematics)
        return reference_algebra(h, J, lambda b: Jdot @ b, lambda: Jdot, v, *args, self.ops)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        staged = self._staged()
        if staged is not None:
            return staged.mass_matrix(self.ops, q)
        return self.robot.symbolic_mass_matrix(variables(q))

    def Y(
        self, q: np.ndarray, v: np.ndarray, qr_dot: np.ndarray, qr_ddot: np.ndarray
    ) -> np.ndarray:
        staged = self._staged()
        if staged is not None:
            return staged.regressor(self.ops, q, v, qr_dot, qr_ddot)
        return self.robot.Y(q, v, qr_dot, qr_ddot)

    def _staged(self) -> StagedNewtonEuler | None:
        return getattr(self.robot.regressor, "staged", None)


def arm(robot: RobotModel, ops: NumericOps) -> NumericArm:
    """The kinematics interface of the backend ``ops`` belongs to."""
    return SymbolicArm(robot, ops) if isinstance(ops, SymbolicOps) else NumericArm(robot)
