"""``satfault init``: a scenario for the user's own arm, written from its URDF.

    satfault init --urdf my_arm.urdf --ee tool0 --out my_arm.yaml
    satfault run my_arm.yaml

Every number the scenario needs is derived from the URDF by a rule stated in the file's
comments, so the file runs as written and tracks:

* the sizes: n joints (the URDF's revolute and prismatic joints, less the locked ones), p task
  axes (all three world axes the end effector can move along at the start, or ``--task-axes``),
  w base parameters of the regressor derived from the URDF;
* Θ̂(0) = ``THETA_FRACTION`` Θ, Θ the URDF's base parameters;
* q0: the middle of each joint's range, or when the path from there fails the checks below,
  the first pose of a fixed-seed draw in the middle half of the ranges (best conditioned
  first), or the user's ``--q0``;
* X^d(t): a sinusoid through X(q0) (the start on the path) whose amplitude is a fraction of
  the arm's length, checked before writing, at the points the pre-run checks use
  (:func:`satfault_drake.checks.desired_joint_path`): reachable, cond J ≤ ``MAX_PATH_CONDITION``,
  every joint ``LIMIT_MARGIN`` of its range inside its limits, and |G(q)| within half the
  faulty actuator's limit (1 − δ)ū; the amplitude is halved until it passes;
* ū: the URDF's ``<limit effort>`` of each joint;
* the gains: scaled by the arm's inertia at q0 (:func:`gains`).

The file is written with :func:`satfault_drake.files.write_atomic`; an existing one is refused
unless ``force``.
"""

from __future__ import annotations

import dataclasses as dc
import json
import math
import os
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from satfault_drake.robot import RobotModel

from satfault_drake.files import BadInput, not_allowed, write_atomic
from satfault_drake.scenario import (
    LAWS,
    MODELS_DIR,
    PACKAGE_PREFIX,
    RobotConfig,
    Scenario,
    load_scenario,
)

# Θ̂(0) as this fraction of the URDF's Θ (a 20 % error on every base parameter).
THETA_FRACTION = 0.8
# The desired path's amplitude as fractions of the arm's length (its chain of joint origins to
# the end effector at q0): along the first two task axes, and the third.
AMPLITUDE = (0.1, 0.1, 0.05)
# Its angular frequency [rad/s] on every axis, and the phases that make it an ellipse.
FREQUENCY = 0.5
PHASES = (0.0, math.pi / 2, 0.0)
# The run's duration [s]: a little more than one period of the path.
DURATION = 15.0
# The path's checks: the Jacobian's condition number along it at most this, each joint at
# least this fraction of its range away from its limits, gravity within this fraction of (1 − δ)ū.
MAX_PATH_CONDITION = 25.0
LIMIT_MARGIN = 0.1
GRAVITY_SHARE = 0.7
# ū of a joint the URDF gives no <limit effort>: this many times the largest gravity torque
# on it along the path (at least a tenth of the largest on any joint), over (1 − δ).
GRAVITY_FACTOR = 3.0
# The servo period of the sampled controller [s].
PERIOD = 0.001
# The fault: δ on every joint from FAULT_ONSET [s].
DELTA = 0.2
FAULT_ONSET = 2.0
# The gains' rule (:func:`gains`): the joint-space bandwidth ω_s [1/s], the largest K_s/M_ii
# [1/s] that condition (20) K_s > 1 may ask for, λ [1/s], Γ₀.
OMEGA_S = 10.0
OMEGA_MAX = 200.0
LAMBDA = 10.0
GAMMA_0 = 10.0
# A quarter of how many start poses are drawn, and how many times the amplitude is halved for each.
POSES = 16
HALVINGS = 3
SEED = 29


class InitError(BadInput):
    """``satfault init`` cannot write a scenario: one line naming the option."""


@dc.dataclass
class InitRequest:
    """What ``satfault init`` was asked for (its options)."""

    urdf: str
    end_effector_frame: str
    law: str = "proposed"
    base_link: str = ""
    lock_joints: dict[str, float] = dc.field(default_factory=dict)
    task_axes: list[int] | None = None
    q0: list[float] | None = None
    package_paths: list[str] = dc.field(default_factory=list)
    theta_fraction: float = THETA_FRACTION


def resolve_urdf(urdf: str, package_paths: Sequence[str] = ()) -> str:
    """The URDF entry a scenario gets for ``--urdf``: this package's models as their
    ``package://satfault_drake/`` URL, any other file as its absolute path.

    A ``package://NAME/PATH`` URL is looked up in ``package_paths`` (folders with a
    package.xml naming NAME, or named NAME), then ``$ROS_PACKAGE_PATH`` and
    ``$AMENT_PREFIX_PATH/share``.

    Raises:
        InitError: no such file, or a package that is not found.
    """
    if urdf.startswith(PACKAGE_PREFIX):
        if not (MODELS_DIR.parent / urdf[len(PACKAGE_PREFIX) :]).is_file():
            raise InitError(not_allowed("--urdf", urdf, "no such file in satfault_drake"))
        return urdf
    if urdf.startswith("package://"):
        name, _, rest = urdf[len("package://") :].partition("/")
        for folder in _package_folders(name, package_paths):
            if (folder / rest).is_file():
                return str((folder / rest).resolve())
        raise InitError(
            not_allowed(
                "--urdf",
                urdf,
                f"package {name!r} not found (give its folder with --package-path, or set "
                "ROS_PACKAGE_PATH)",
            )
        )
    path = Path(urdf).expanduser()
    if not path.is_file():
        raise InitError(not_allowed("--urdf", urdf, "no such file"))
    return str(path.resolve())


def _package_folders(name: str, package_paths: Sequence[str]) -> list[Path]:
    from satfault_drake.robot import upstream_packages

    out = []
    roots = [Path(p) for p in package_paths]
    for var in ("ROS_PACKAGE_PATH",):
        roots += [Path(p) for p in os.environ.get(var, "").split(os.pathsep) if p]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            roots.append(Path(prefix) / "share" / name)
    for root in roots:
        if root.name == name or upstream_packages(root).get(name) == str(root):
            out.append(root)
        elif (root / name).is_dir():
            out.append(root / name)
    return out


def _robot_config(request: InitRequest, urdf: str) -> RobotConfig:
    """The robot section: the URDF's actuators (its transmissions, else one per joint), its
    free root welded (``--base-link``, else the free link itself)."""
    from pydrake.multibody.plant import MultibodyPlant

    from satfault_drake.robot import add_robot, prepare_urdf

    config = RobotConfig(
        urdf=urdf,
        end_effector_frame=request.end_effector_frame,
        task_axes=[0, 1, 2],
        regressor="from_urdf",
        base_link=request.base_link,
        package_paths=list(request.package_paths),
        lock_joints=dict(request.lock_joints),
    )
    from xml.etree import ElementTree

    try:
        root = ElementTree.fromstring(prepare_urdf(config).content)
        has_transmissions = root.find("transmission") is not None
    except ElementTree.ParseError:
        has_transmissions = False
    config.actuate = "transmissions" if has_transmissions else "all_joints"
    if not config.base_link:
        plant = MultibodyPlant(0.0)
        add_robot(plant, config)
        plant.Finalize()
        free = [plant.get_body(b).name() for b in plant.GetFloatingBaseBodies()]
        if free:
            config.base_link = free[0]
    return config


def _task_axes(full: RobotModel) -> list[int]:
    """The world axes the end effector moves along independently: all three when some start
    pose (:func:`start_poses`) has them so (cond J < 100), else the best pair, else one axis."""
    from satfault_drake.robot import condition_number

    n = full.n
    Js = [full.jacobian(q) for q in start_poses(full, sort=False)]
    for group in (([0, 1, 2],), ([0, 2], [0, 1], [1, 2]), ([2], [0], [1])):
        choices = [
            (min(condition_number(J[axes]) for J in Js), axes) for axes in group if len(axes) <= n
        ]
        good = [c for c in choices if c[0] < 100.0]
        if good:
            return min(good)[1]
    raise InitError("--ee: the end effector does not move with the joints")


def _ranges(robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """Each joint's range for the start pose: its limits, [-π, π] where it has none."""
    _, lower, upper = robot.joint_limits()
    lo = np.where(np.isfinite(lower), lower, -math.pi)
    hi = np.where(np.isfinite(upper), upper, math.pi)
    return lo, hi


def start_poses(robot: RobotModel, sort: bool = True) -> list[np.ndarray]:
    """The start poses tried, in order: the middle of the joints' ranges, then 4 POSES poses
    drawn (fixed seed) in the middle half of the ranges, best conditioned J first (``sort``;
    else as drawn)."""
    lo, hi = _ranges(robot)
    mid, half = 0.5 * (lo + hi), 0.25 * (hi - lo)
    rng = np.random.default_rng(SEED)
    drawn = [mid + half * rng.uniform(-1.0, 1.0, robot.n) for _ in range(4 * POSES)]
    if not sort:
        return [mid, *drawn]
    drawn.sort(key=lambda q: robot.jacobian_condition(q))
    return [mid, *drawn]


def arm_length(robot: RobotModel, q: np.ndarray) -> float:
    """The length of the chain of joint origins to the end effector at q [m]."""
    plant, context = robot.plant, robot._context
    robot._set_q(q)
    points = [
        plant.get_joint(i).frame_on_child().CalcPoseInWorld(context).translation()
        for i in plant.GetJointIndices()
        if plant.get_joint(i).num_velocities() == 1
    ]
    points.append(robot._ee.CalcPoseInWorld(context).translation())
    return float(np.sum(np.linalg.norm(np.diff(np.array(points), axis=0), axis=1)))


def gains(robot: RobotModel, q0: np.ndarray, theta: np.ndarray) -> dict[str, list[float]]:
    """The gains scaled to the arm, from its mass matrix M and Jacobian J at q0.

    * K_s,i = ω_s M_ii, raised to 1.05 (condition (20) K_s > I) where that keeps
      K_s/M_ii ≤ ω_max: every joint's s decays at about ω_s, however heavy its link;
    * K_J,k = ½ ω_s min_i M_ii/‖J_i‖² over the joints that move the end effector: J^T K_J J
      adds at most ½ ω_s to any joint's bandwidth;
    * λ_k = LAMBDA; K_P,i = 1, K_ξ,i = 3 (condition (21) K_ξ > (1 + K_P²)/2);
    * Γ_k = Γ₀ max(|Θ_k|, 10⁻³ ‖Θ‖∞)/‖Θ‖∞: each estimate adapts in proportion to its size;
    * Γ_δ,i = 1.
    """
    M = np.diag(robot.mass_matrix(q0))
    K_s = [max(OMEGA_S * m, 1.05 if 1.05 <= OMEGA_MAX * m else 0.0) for m in M]
    J = robot.jacobian(q0)
    reach = np.sum(J**2, axis=0)
    moving = reach > 1e-6
    K_J = 0.5 * OMEGA_S * float(np.min(M[moving] / reach[moving]))
    top = float(np.max(np.abs(theta)))
    Gamma = [GAMMA_0 * max(abs(x), 1e-3 * top) / top for x in theta]
    return {
        "K_s": [_round(k) for k in K_s],
        "K_J": [_round(K_J)] * robot.p,
        "K_P": [1.0] * robot.n,
        "K_xi": [3.0] * robot.n,
        "lam": [LAMBDA] * robot.p,
        "Gamma": [_round(g) for g in Gamma],
        "Gamma_delta": [1.0] * robot.n,
    }


def _effort_limits(robot: RobotModel) -> tuple[list[float], list[int]]:
    """Each joint's <limit effort> (inf where the URDF has none), and those joints."""
    limits = [math.inf] * robot.n
    for k in robot.plant.GetJointActuatorIndices():
        actuator = robot.plant.get_joint_actuator(k)
        limits[actuator.joint().velocity_start()] = float(actuator.effort_limit())
    return limits, [j for j, u in enumerate(limits) if not math.isfinite(u)]


def _round(x: float, digits: int = 4) -> float:
    return float(f"{x:.{digits}g}")


@dc.dataclass
class Plan:
    """What a scenario is written from: the start, the path, the checks it passed."""

    q0: np.ndarray
    center: list[float]
    amplitude: list[float]
    length: float
    worst_condition: float
    limit_margin: float
    pose_rule: str


def _path_problems(
    scenario: Scenario, robot: RobotModel, lo: np.ndarray, hi: np.ndarray
) -> tuple[str | None, float, float]:
    """The first check the desired path fails (None if none), its worst cond J and its
    smallest distance to a joint limit as a fraction of the range."""
    from satfault_drake.checks import REACH_TOL, desired_joint_path

    path = desired_joint_path(scenario, robot)
    if np.any(path.residual > REACH_TOL):
        return "out of reach", math.inf, 0.0
    conditions = [robot.jacobian_condition(q) for q in path.q]
    worst = float(max(conditions))
    if worst > MAX_PATH_CONDITION:
        return f"cond J reaches {worst:.3g}", worst, 0.0
    _, lower, upper = robot.joint_limits()
    limited = np.isfinite(lower) & np.isfinite(upper)
    span = np.where(limited, hi - lo, 1.0)
    margin = np.minimum(path.q - lower, upper - path.q) / span
    margin = np.where(limited, margin, 1.0)
    smallest = float(margin.min())
    if smallest < LIMIT_MARGIN:
        return "too near a joint limit", worst, smallest
    u_max = np.asarray(scenario.actuator.u_max, dtype=float)
    room = GRAVITY_SHARE * (1.0 - np.asarray(scenario.actuator.delta)) * u_max
    heavy = max(float(np.max(np.abs(robot.gravity(q)) / room)) for q in path.q[::4])
    if heavy > 1.0:
        return "gravity above the actuators' share", worst, smallest
    return None, worst, smallest


def plan(scenario: Scenario, robot: RobotModel, q0: np.ndarray | None) -> Plan:
    """The start pose and the path: the first that passes the checks (see the module doc).

    Raises:
        InitError: no start pose and amplitude pass them.
    """
    lo, hi = _ranges(robot)
    poses = [np.asarray(q0, dtype=float)] if q0 is not None else start_poses(robot)
    p = robot.p
    phases = list(PHASES[:p]) if p > 1 else [0.0]
    tried = []
    u_max = np.asarray(scenario.actuator.u_max, dtype=float)
    room = GRAVITY_SHARE * (1.0 - np.asarray(scenario.actuator.delta)) * u_max
    for k, q in enumerate(poses):
        if robot.jacobian_condition(q) > MAX_PATH_CONDITION:
            tried.append("singular start")
            continue
        if np.any(np.abs(robot.gravity(q)) > room):
            tried.append("gravity above the actuators' share at the start")
            continue
        x0 = robot.ee_position(q)
        length = arm_length(robot, q)
        scale = 1.0
        for _ in range(HALVINGS + 1):
            amplitude = [_round(scale * a * length, 3) for a in AMPLITUDE[:p]]
            center = [
                _round(x - a * math.sin(ph), 10)
                for x, a, ph in zip(x0, amplitude, phases, strict=True)
            ]
            # the start on the path: X^d(0) = X(q0) to the rounding of the written numbers
            scenario.initial.q = [float(x) for x in q]
            tr = scenario.trajectory
            tr.center, tr.amplitude, tr.phase = center, amplitude, phases
            tr.rate, tr.frequency = [0.0] * p, [FREQUENCY] * p
            problem, worst, margin = _path_problems(scenario, robot, lo, hi)
            if problem is None:
                rule = (
                    "the user's --q0"
                    if q0 is not None
                    else "the middle of each joint's range"
                    if k == 0
                    else f"pose {k} of the fixed-seed draw (seed {SEED}) in the middle half of "
                    "the ranges, best conditioned first (the middle failed the path's checks)"
                )
                return Plan(q, center, amplitude, length, worst, margin, rule)
            tried.append(problem)
            scale *= 0.5
    what = "--q0" if q0 is not None else "the start poses"
    raise InitError(
        f"{what}: no desired path around the start passes the checks "
        f"({', '.join(sorted(set(tried)))}); "
        "give another start with --q0 or other --task-axes"
    )


def build_scenario(request: InitRequest) -> tuple[str, Scenario, Plan]:
    """The scenario text (commented YAML), the scenario it loads as, and its plan.

    Raises:
        InitError, ScenarioError: one line naming the option or the URDF's field.
    """
    from satfault_drake.checks import check_against_robot
    from satfault_drake.robot import RobotModel

    if request.law not in LAWS:
        raise InitError(not_allowed("--law", request.law, f"allowed: {', '.join(LAWS)}"))
    if not (0.0 <= request.theta_fraction and math.isfinite(request.theta_fraction)):
        raise InitError(not_allowed("--theta-fraction", request.theta_fraction, "a number >= 0"))
    urdf = resolve_urdf(request.urdf, request.package_paths)
    config = _robot_config(request, urdf)
    full = RobotModel(config)  # the 3 axes, to choose the task's
    lo, hi = _ranges(full)
    probe = np.asarray(request.q0, dtype=float) if request.q0 is not None else 0.5 * (lo + hi)
    if probe.shape != (full.n,):
        raise InitError(not_allowed("--q0", request.q0, f"{full.n} joint positions"))
    if request.task_axes is not None:
        axes = list(request.task_axes)
        if not axes or any(a not in (0, 1, 2) for a in axes) or len(set(axes)) < len(axes):
            raise InitError(not_allowed("--task-axes", axes, "distinct world axes 0, 1, 2"))
        if len(axes) > full.n:
            raise InitError(
                not_allowed("--task-axes", axes, f"at most {full.n} for {full.n} joints")
            )
    else:
        axes = _task_axes(full)
    config.task_axes = axes
    robot = RobotModel(config) if axes != [0, 1, 2] else full
    n = robot.n
    u_max, missing = _effort_limits(robot)
    scenario = Scenario(robot=config)
    scenario.backend = "symbolic"
    scenario.controller.law = request.law
    scenario.actuator.u_max = [float(u) for u in u_max]
    scenario.actuator.delta = [DELTA] * n
    scenario.actuator.fault_onset = FAULT_ONSET
    scenario.duration = DURATION
    result = plan(scenario, robot, None if request.q0 is None else probe)
    if missing:  # ū where the URDF gives none: GRAVITY_FACTOR × the path's gravity load
        from satfault_drake.checks import desired_joint_path

        path = desired_joint_path(scenario, robot)
        load = np.max(np.abs([robot.gravity(q) for q in path.q]), axis=0)
        floor = 0.1 * float(load.max()) if load.max() > 0 else 1.0
        for j in missing:
            u_max[j] = _round(GRAVITY_FACTOR * max(float(load[j]), floor) / (1.0 - DELTA), 3)
        scenario.actuator.u_max = [float(u) for u in u_max]
    theta = robot.theta_true
    g = gains(robot, result.q0, theta)
    text = scenario_text(request, config, robot, result, g, u_max)
    loaded = load_scenario(data=text)
    check_against_robot(loaded, robot)
    return text, loaded, result


def _flow(value: object) -> str:
    """A value as YAML flow text (numbers as Python writes them, strings quoted)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return ".inf" if value == math.inf else repr(float(value))
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    raise TypeError(type(value))


def _comment(text: str, indent: str = "") -> list[str]:
    """``text`` as comment lines of at most 100 characters."""
    out = []
    for paragraph in text.splitlines():
        wrapped = textwrap.wrap(paragraph, width=98 - len(indent), break_on_hyphens=False)
        out += [f"{indent}# {line}" for line in wrapped or [""]]
    return out


def _section(name: str | None, entries: Sequence[tuple[str, object, str]], indent: str = "") -> str:
    """``name:`` and its ``key: value`` lines, each after its comment lines."""
    lines = [f"{indent}{name}:"] if name else []
    inner = indent + ("  " if name else "")
    for key, value, comment in entries:
        lines += _comment(comment, inner)
        if isinstance(value, str) and value.startswith("\n"):  # a nested section
            lines.append(f"{inner}{key}:{value}")
        else:
            lines.append(f"{inner}{key}: {_flow(value)}")
    return "\n".join(lines) + "\n"


def scenario_text(
    request: InitRequest,
    config: RobotConfig,
    robot: RobotModel,
    result: Plan,
    g: dict[str, list[float]],
    u_max: list[float],
) -> str:
    """The scenario as commented YAML: every field with what it is and where it came from."""
    n, p, w = robot.n, robot.p, robot.w
    names, lower, upper = robot.joint_limits()
    theta = robot.theta_true
    theta_hat = [_round(request.theta_fraction * x) for x in theta]
    axes_names = "".join("xyz"[a] for a in config.task_axes)
    law = request.law
    stem = Path(config.urdf).stem
    notes = robot.notes.removeprefix("robot.urdf: ") if robot.notes else ""
    head = [
        f"Written by `satfault init` from {config.urdf}.",
        f"The arm: n = {n} joints ({', '.join(names)}), the end effector "
        f"{config.end_effector_frame!r}"
        f" along world {axes_names} (p = {p}), w = {w} base parameters of the regressor",
        "derived from the URDF (satfault_drake/urdf_regressor.py, rnea_regressor.py).",
        "Every number below follows from the URDF by the rule its comment states",
        "(satfault_drake/init.py); change any of them, then `satfault run` this file.",
        "The desired path was checked before writing, at the points the pre-run checks use",
        f"(every {0.05:g} s): reachable, cond J <= {result.worst_condition:.3g} (at most "
        f"{MAX_PATH_CONDITION:g} allowed),",
        f"every joint at least {result.limit_margin:.0%} of its range inside its limits (at least "
        f"{LIMIT_MARGIN:.0%} allowed),"
        if np.isfinite(lower).any() or np.isfinite(upper).any()
        else "the joints have no limits in the URDF,",
        f"gravity within {GRAVITY_SHARE:.0%} of each faulty actuator's limit (1 - delta) u_max.",
    ]
    if notes:
        head.append(f"Loading the URDF: {notes}.")
    locks = config.lock_joints
    robot_entries: list[tuple[str, object, str]] = [
        ("urdf", config.urdf, "The arm's URDF (--urdf)."),
        (
            "end_effector_frame",
            config.end_effector_frame,
            "The frame whose origin is X = h(q) (--ee).",
        ),
        (
            "task_axes",
            config.task_axes,
            "The world axes (0 = x, 1 = y, 2 = z) of the task X"
            + (
                " (--task-axes)."
                if request.task_axes is not None
                else ": those the end effector moves along independently at q0."
            ),
        ),
        (
            "regressor",
            config.regressor,
            "Y(q, q̇, q̇r, q̈r) derived from the URDF; its inertial zeros known.",
        ),
        ("plant_time_step", 0.0, "A continuous plant."),
        ("mass_scale", 1.0, "The URDF's masses as they are."),
        (
            "base_link",
            config.base_link,
            "The URDF's free root link, welded to the world"
            + (
                " (--base-link)."
                if request.base_link
                else " (found free in the URDF)."
                if config.base_link
                else "; empty: the URDF fixes its root itself."
            ),
        ),
        ("base_pose", [], "base_link at the world's origin."),
        (
            "actuate",
            config.actuate,
            "The URDF's <transmission>s."
            if config.actuate == "transmissions"
            else "One actuator per joint (the URDF has no <transmission>).",
        ),
        (
            "package_paths",
            config.package_paths,
            "Folders of ROS packages the URDF's package:// URIs use (--package-path).",
        ),
        (
            "lock_joints",
            dict(locks),
            "Joints welded at a position [rad or m] (--lock JOINT=VALUE): fingers, a mimic pair..."
            if locks
            else "Joints welded at a position [rad or m] (--lock JOINT=VALUE); none.",
        ),
        (
            "enforce_joint_limits",
            False,
            "Not enforced (Drake enforces them on a discrete plant only); summary.json "
            "reports each joint against its limits.",
        ),
    ]
    a_rule = (
        f"{AMPLITUDE[0]:g}, {AMPLITUDE[1]:g}, {AMPLITUDE[2]:g} of the arm's length"
        f" ({result.length:.3g} m, its joint origins to the end effector at q0)"
    )
    traj = [
        (
            "center",
            result.center,
            "X(q0) - amplitude ⊙ sin(phase): the start lies on the path [m].",
        ),
        ("rate", [0.0] * p, "No drift [m/s]."),
        ("amplitude", result.amplitude, f"{a_rule}, halved until the path passes its checks [m]."),
        ("frequency", [FREQUENCY] * p, "[rad/s], a period of 12.6 s."),
        ("phase", list(PHASES[:p]) if p > 1 else [0.0], "An ellipse in the first two axes [rad]."),
    ]
    gains_entries = [
        (
            "K_s",
            g["K_s"],
            f"ω_s M_ii(q0), ω_s = {OMEGA_S:g} 1/s; raised to 1.05 (condition (20) K_s > I)\n"
            f"where that keeps K_s/M_ii <= {OMEGA_MAX:g} 1/s (a lighter joint breaks (20): "
            "a warning).",
        ),
        (
            "K_J",
            g["K_J"],
            "½ ω_s min_i M_ii/‖J_i‖² over the joints moving the end effector, at q0.",
        ),
        ("K_P", g["K_P"], "Weight of ξ in (17)."),
        ("K_xi", g["K_xi"], "Decay of the filter (15); condition (21) K_xi > (1 + K_P²)/2."),
        ("lam", g["lam"], "λ in q̇r = J⁺(Ẋ^d − λe) [1/s]."),
        (
            "Gamma",
            g["Gamma"],
            f"Γ₀ max(|Θ_k|, 1e-3 ‖Θ‖∞)/‖Θ‖∞, Γ₀ = {GAMMA_0:g}: each estimate adapts by its size.",
        ),
        ("Gamma_delta", g["Gamma_delta"], "Adaptation gain of δ̂ (18)."),
        ("K", 100.0, "Gating exponent of the Θ̂ law (19)."),
        ("K_delta", 100.0, "Gating exponent of the δ̂ law (18)."),
    ]
    controller = [
        ("law", law, "--law: ideal = law (2), aux = (5)-(6), proposed = (15)-(21)."),
        (
            "gains",
            "\n" + _section(None, gains_entries, "    ").rstrip("\n"),
            "Diagonal gains, scaled to the arm at q0.",
        ),
        ("qr_ddot", "exact", "q̈r as the time derivative of q̇r."),
        (
            "damping",
            0.0,
            "The plain pseudo-inverse (the path keeps away from singular configurations).",
        ),
    ]
    _, missing = _effort_limits(robot)
    u_rule = "ū: each joint's <limit effort> in the URDF [N·m or N]"
    if missing:
        u_rule += (
            f";\njoint(s) {', '.join(names[j] for j in missing)} have none: {GRAVITY_FACTOR:g} x "
            "the largest gravity torque on the joint along the path (at least a tenth of the "
            "largest on any joint), / (1 - delta)"
        )
    actuator = [
        ("u_max", [float(u) for u in u_max], u_rule + "."),
        ("delta", [DELTA] * n, f"A {DELTA:.0%} loss of effectiveness on every joint."),
        ("fault_onset", FAULT_ONSET, "From this time on [s]."),
    ]
    q0 = [_round(float(x), 10) for x in result.q0]
    limits = ", ".join(
        f"[{lo:.4g}, {hi:.4g}]" if math.isfinite(lo) and math.isfinite(hi) else "none"
        for lo, hi in zip(lower, upper, strict=True)
    )
    initial = [
        ("q", q0, f"q0 [rad or m]: {result.pose_rule}.\nThe joints' limits: {limits}."),
        ("v", [0.0] * n, "At rest."),
        (
            "theta_hat",
            theta_hat,
            f"Θ̂(0) = {request.theta_fraction:g} Θ, Θ the URDF's base parameters (4 digits).",
        ),
        ("delta_hat", [0.0] * n, "No fault assumed at the start."),
        ("xi", [0.0] * n, "The filter at rest."),
    ]
    top = [
        ("name", f"{stem}_{law}", "A short name, in summaries and figure titles."),
        (
            "description",
            f"{stem} ({n} joints), {law} law, the URDF's effort limits, a {DELTA:.0%} fault "
            f"from t = {FAULT_ONSET:g} s",
            "One line saying what the run shows.",
        ),
        (
            "backend",
            "symbolic",
            "symbolic: each block its own C++ system; python: each block a Python system; "
            "compiled (or fastest): the blocks fused into one compiled function, the fastest "
            "run, built once per arm and law by the machine's C compiler.",
        ),
        ("duration", DURATION, "Simulated time [s], a little more than one period of the path."),
        (
            "log_period",
            0.01,
            "[s]. The simulator and limits sections keep their defaults (scenario.py).",
        ),
    ]
    text = "\n".join(_comment(" ".join(head))) + "\n"
    text += _section(None, top)
    text += "# The arm.\n" + _section("robot", robot_entries)
    text += "# X^d(t) = center + amplitude ⊙ sin(frequency t + phase) [m].\n" + _section(
        "trajectory", traj
    )
    text += "# The control law and its gains.\n" + _section("controller", controller)
    text += "# The actuator (3)-(4): sat((1 − δ) ⊙ τᵖ), limits ±u_max.\n" + _section(
        "actuator", actuator
    )
    text += "# The initial state.\n" + _section("initial", initial)
    text += "# The controller as a device runs it.\n"
    text += _section(
        "time_model",
        [
            (
                "kind",
                "sampled",
                "The controller's states updated at the servo period and held between "
                "(continuous: integrated with the plant, where the switching of sgn(s) makes "
                "the integrator's steps short).",
            ),
            ("period", PERIOD, "The servo period [s] (1 kHz)."),
        ],
    )
    return text


def init_scenario(
    request: InitRequest, out: str | Path, *, force: bool = False
) -> tuple[Path, Scenario, Plan]:
    """Writes the scenario of ``request`` to ``out`` (atomically; an existing file refused
    unless ``force``) and returns its path, the scenario and its plan.

    Raises:
        InitError, ScenarioError: bad options or a URDF that does not fit, before anything is
            written.
    """
    path = Path(out)
    if path.is_dir():
        raise InitError(f"--out {path}: is a folder, expected a file name")
    if path.exists() and not force:
        raise InitError(f"--out: {path} already exists; use --force to replace")
    text, scenario, result = build_scenario(request)
    return write_atomic(path, text), scenario, result
