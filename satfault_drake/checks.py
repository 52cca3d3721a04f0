"""Checks of a scenario against the paper's assumptions, made before the run.

The paper's results rest on assumptions that a scenario can break without being malformed:

* Assumption 2, |g_i(q)| < ū_i: the actuators can hold the arm against gravity. It is checked
  along the desired path, at the joint configurations q_d(t) that put the end effector on
  X^d(t) (found by inverse kinematics, continued from the start configuration).
* The desired path must be reachable: a point where inverse kinematics cannot reach X^d(t)
  is reported with its time and the distance left.
* The law's conditions on the gains, (12) or (20)-(21) (:attr:`satfault_drake.laws.Law.warnings`),
  and the gains a scenario lists that its law does not read.

These are warnings: the run proceeds, and its summary lists them. Out-of-range values (δ
outside [0, 1), for one) are errors of the config classes' own checks
(:meth:`satfault_drake.scenario.Scenario.check`, run when a scenario is loaded); lists of the
wrong size for the arm and a start at a singular configuration are errors of
:func:`check_against_robot`, run once the robot is built.
"""

from __future__ import annotations

import dataclasses as dc
import hashlib

import numpy as np

from satfault_drake.files import not_allowed
from satfault_drake.laws import Law, law_of
from satfault_drake.robot import RobotModel, urdf_path
from satfault_drake.scenario import Scenario, ScenarioError, Sizes, load_warnings
from satfault_drake.systems.backends import backend_of
from satfault_drake.systems.desired_trajectory import desired, trajectory_arrays

# Spacing of the checked points of the desired path [s], at most this many points.
CHECK_SPACING = 0.05
MAX_CHECK_POINTS = 2000
# The end effector counts as on X^d within this distance [m].
REACH_TOL = 1e-6


def resolve_backend(backend: str) -> tuple[str, str | None]:
    """The backend a scenario's ``backend`` runs on, and why when it is not the one named
    (:meth:`satfault_drake.systems.backends.Backend.resolve`): ``fastest`` is ``compiled``
    where a C compiler is found, else ``fused``, with a one-line note saying so; any other
    is itself.

    Args:
        backend: the scenario's ``backend`` field.

    Returns:
        (the name of the backend to build, the note or None).
    """
    chosen, note = backend_of(backend).resolve()
    return chosen.name, note


def check_against_robot(scenario: Scenario, robot: RobotModel) -> None:
    """The checks that need the arm or the machine: the backend they allow (``compiled``
    needs a C compiler), each list's size, p <= n, the start away from a singularity. An empty
    ``actuator.u_max`` is filled in here with the URDF's effort limits (so the run's
    scenario.yaml records them).

    Raises :class:`ScenarioError`, one line naming the field.
    """
    backend, _ = backend_of(scenario.backend).resolve()
    robot.check_backend(backend)
    if backend.missing() is not None:
        raise ScenarioError(not_allowed("backend", scenario.backend, backend.refusal))
    if not scenario.actuator.u_max:  # [] takes the URDF's effort limits (refused where missing)
        scenario.actuator.u_max = robot.effort_limits(field="actuator.u_max")
    n, p, w = robot.n, robot.p, robot.w
    axes = scenario.robot.task_axes
    if p > n:
        raise ScenarioError(
            not_allowed("robot.task_axes", axes, f"at most {n} axes for an arm of {n} joints")
        )
    scenario.check_sizes(Sizes(n=n, p=p, w=w))
    q0 = scenario.initial.q
    cond = robot.jacobian_condition(np.asarray(q0, dtype=float))
    limit = scenario.limits.max_jacobian_condition
    if not cond <= limit:
        raise ScenarioError(
            not_allowed(
                "initial.q",
                q0,
                f"singular configuration (cond J = {cond:.3g} > limits.max_jacobian_condition "
                f"= {limit:g}); start away from it",
            )
        )


@dc.dataclass
class DesiredJointPath:
    """Joint configurations along the desired path: q[k] puts the end effector on X^d(t[k])."""

    t: np.ndarray
    q: np.ndarray
    # ‖h(q[k]) − X^d(t[k])‖ [m]: above REACH_TOL where X^d was not reached.
    residual: np.ndarray


# The paths found in this process (desired_joint_path), by what they depend on: the arm's
# kinematics (its robot fields but the masses, and its URDF file), the desired trajectory, the
# start and the duration. A sweep's worker over the numbers (ū, δ, masses) finds its path
# once. The oldest out past this many.
_PATHS: dict[bytes, DesiredJointPath] = {}
PATHS_MAX = 16


def _path_key(scenario: Scenario, robot: RobotModel) -> bytes | None:
    """The key of the path in :data:`_PATHS`; None for a robot model of another class (its
    inverse kinematics may be its own) or a URDF that cannot be read."""
    if type(robot) is not RobotModel:
        return None
    config = robot.config
    try:
        urdf = urdf_path(config.urdf).read_bytes()
    except OSError:
        return None
    fields = (
        repr(dc.replace(config, mass_scale=1.0)),  # (the masses move no frame)
        repr(scenario.trajectory),
        repr([float(x) for x in scenario.initial.q]),
        repr(float(scenario.duration)),
        repr((CHECK_SPACING, MAX_CHECK_POINTS, REACH_TOL)),
    )
    digest = hashlib.sha256(urdf)
    for text in fields:
        digest.update(text.encode() + b"\0")
    return digest.digest()


def desired_joint_path(scenario: Scenario, robot: RobotModel) -> DesiredJointPath:
    """Inverse kinematics along X^d(t), from the start configuration, continued in time.

    Args:
        scenario: gives the desired trajectory, the start configuration and the duration.
        robot: the arm's model.

    Returns:
        The path (a copy of the one found before for the same kinematics, trajectory, start
        and duration in this process).
    """
    key = _path_key(scenario, robot)
    found = _PATHS.get(key) if key is not None else None
    if found is None:
        found = _find_path(scenario, robot)
        if key is not None:
            while len(_PATHS) >= PATHS_MAX:
                del _PATHS[next(iter(_PATHS))]
            _PATHS[key] = found
    return DesiredJointPath(t=found.t.copy(), q=found.q.copy(), residual=found.residual.copy())


def _find_path(scenario: Scenario, robot: RobotModel) -> DesiredJointPath:
    count = int(min(MAX_CHECK_POINTS, np.ceil(scenario.duration / CHECK_SPACING))) + 1
    times = np.linspace(0.0, scenario.duration, count)
    arrays = trajectory_arrays(scenario.trajectory)
    q = np.asarray(scenario.initial.q, dtype=float)
    qs, residuals = [], []
    for t in times:
        q, r = robot.inverse_kinematics(desired(t, *arrays)[0], q, tol=REACH_TOL * 1e-3)
        qs.append(q)
        residuals.append(r)
    return DesiredJointPath(t=times, q=np.array(qs), residual=np.array(residuals))


def _gravity_along(path: DesiredJointPath, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """The reached points of the path and |G(q_d)| at each (rows), per joint (columns)."""
    reached = np.flatnonzero(path.residual <= REACH_TOL)
    g = np.abs(np.array([robot.gravity(path.q[k]) for k in reached])).reshape(-1, robot.n)
    return reached, g


def gravity_margin(scenario: Scenario, robot: RobotModel | None = None) -> np.ndarray:
    """ū_i − max_t |g_i(q_d(t))| per joint over the reachable part of the desired path."""
    robot = robot or RobotModel(scenario.robot)
    _, g = _gravity_along(desired_joint_path(scenario, robot), robot)
    peak = g.max(axis=0) if g.size else np.zeros(robot.n)
    return np.asarray(scenario.actuator.u_max, dtype=float) - peak


def assumption_warnings(scenario: Scenario, robot: RobotModel | None = None) -> list[str]:
    """Assumption 2 and the reach of the desired path, as one-line warnings."""
    robot = robot or RobotModel(scenario.robot)
    path = desired_joint_path(scenario, robot)
    out = []
    missed = np.flatnonzero(path.residual > REACH_TOL)
    if missed.size:
        out.append(
            f"trajectory: the desired path is out of reach at t = {path.t[missed[0]]:.3g} s "
            f"({missed.size} of {path.t.size} checked points; the end effector stays "
            f"{path.residual[missed].max():.3g} m away at worst)"
        )
    reached, g = _gravity_along(path, robot)
    if reached.size == 0:
        return out
    u_max = np.asarray(scenario.actuator.u_max, dtype=float)
    peak = g.max(axis=0)
    for j in np.flatnonzero(peak >= u_max):
        k = reached[int(np.argmax(g[:, j]))]
        out.append(
            f"Assumption 2 (|g_i(q)| < u_max_i) fails at joint {j + 1}: holding the arm on the "
            f"desired path takes |g| = {peak[j]:.4g} N·m at t = {path.t[k]:.3g} s, above "
            f"actuator.u_max = {u_max[j]:g} (margin {u_max[j] - peak[j]:.3g} N·m)"
        )
    return out


def pre_run_warnings(
    scenario: Scenario, robot: RobotModel | None = None, law: Law | None = None
) -> list[str]:
    """Every warning about a valid scenario: the backend ``fastest`` falls back to (no C
    compiler), the gains its law does not read, the law's conditions ((12), (20)-(21)),
    Assumption 2, reach.

    Args:
        scenario: the scenario.
        robot: its arm (built unless given).
        law: its :class:`~satfault_drake.laws.Law` (default: the one it names).

    Returns:
        One line per warning.
    """
    note = resolve_backend(scenario.backend)[1]
    first = [note] if note else []
    conditions = (law or law_of(scenario)).warnings(scenario)
    return first + load_warnings(scenario) + conditions + assumption_warnings(scenario, robot)
