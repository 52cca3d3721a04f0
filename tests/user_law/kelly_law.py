"""A user's law, outside the package: saturated task-space PD with adaptive gravity compensation.

After R. Kelly, V. Santibáñez and F. Reyes, "On saturated-proportional derivative feedback with
adaptive gravity compensation of robot manipulators", Int. J. Adaptive Control and Signal
Processing 10 (1996) 465-479, here in task space (the scenarios' X^d) with the gradient update:

    τ = −Jᵀ K_p tanh(e) − K_v q̇ + Y_g(q) θ̂,     θ̂̇ = −Γ Y_g(q)ᵀ (q̇ + ε Jᵀ tanh(e))

with e = h(q) − X^d the task error, Y_g(q) = Y(q, 0, 0, 0) the gravity regressor (G(q) =
Y_g(q) Θ), K_p per task axis, K_v per joint. Its blocks: the package's desired trajectory and
task-space reference (for e, J and the log's s, which reads ``lam``), the two below, and the
package's actuator (3)-(4); its monitor V = ½q̇ᵀMq̇ + ½eᵀK_p e + ½Θ̃ᵀΓ⁻¹Θ̃. A scenario names it
``controller.law: kelly_law:KELLY`` (this folder on the Python path, or the scenario's own).
"""

from __future__ import annotations

import dataclasses as dc
import typing

import numpy as np

from satfault_drake import Block, DiagonalGains, Law, Setup, State
from satfault_drake.robot import arm
from satfault_drake.systems import actuator, desired_trajectory, task_space_reference


@dc.dataclass
class KellyGains(DiagonalGains):
    """The law's gains, each the diagonal of its matrix."""

    # K_p, per task axis [N]: the saturated proportional gain.
    K_p: list[float] = dc.field(default_factory=lambda: [20.0, 20.0])
    # K_v, per joint [N m s/rad]: the derivative (damping) gain.
    K_v: list[float] = dc.field(default_factory=lambda: [8.0, 8.0])
    # Gamma, per parameter: adaptation gain of θ̂.
    Gamma: list[float] = dc.field(default_factory=lambda: [1.0, 1.0, 1.0, 1.0])
    # lambda, per task axis: the reference's s = q̇ − J⁺(Ẋ^d − λe) (logged, not fed back).
    lam: list[float] = dc.field(default_factory=lambda: [20.0, 20.0])
    # epsilon: weight of the position error in the update.
    epsilon: float = 1.0

    SIZES: typing.ClassVar[dict[str, str]] = {"K_p": "p", "K_v": "n", "Gamma": "w", "lam": "p"}
    SCALARS: typing.ClassVar[tuple[str, ...]] = ("epsilon",)


def _gravity_regressor(setup: Setup, ops, q):  # noqa: ANN001, ANN202
    n = setup.robot.n
    zero = 0.0 * q
    return arm(setup.robot, ops).Y(q, zero, zero, zero).reshape(n, setup.robot.w)


def controller(setup: Setup) -> Block:
    """τ = −Jᵀ K_p tanh(e) − K_v q̇ + Y_g(q) θ̂; ``tau_pd`` (the PD part) is logged."""
    robot, g = setup.robot, setup.gains
    n, p, w = robot.n, robot.p, robot.w
    K_p, K_v = np.asarray(g.K_p, dtype=float), np.asarray(g.K_v, dtype=float)

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        q, v = u["state"][:n], u["state"][n:]
        J = u["J"].reshape(p, n)
        pd = -J.T @ (K_p * ops.tanh(u["e"])) - K_v * v
        tau = pd + _gravity_regressor(setup, ops, q) @ u["theta_hat"]
        return {"tau_cmd": tau, "tau_pd": pd}, None

    inputs = {"state": 2 * n, "e": p, "J": p * n, "theta_hat": w}
    return Block(
        "kelly_controller", inputs, {"tau_cmd": n, "tau_pd": n}, equation, logged=("tau_pd",)
    )


def gravity_estimator(setup: Setup) -> Block:
    """θ̂̇ = −Γ Y_g(q)ᵀ (q̇ + ε Jᵀ tanh(e)), guarded like the package's estimates."""
    robot, g = setup.robot, setup.gains
    n, p = robot.n, robot.p
    Gamma, eps = np.asarray(g.Gamma, dtype=float), float(g.epsilon)

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        q, v = u["state"][:n], u["state"][n:]
        J = u["J"].reshape(p, n)
        drive = v + eps * (J.T @ ops.tanh(u["e"]))
        return {}, -Gamma * (_gravity_regressor(setup, ops, q).T @ drive)

    theta0 = np.asarray(setup.scenario.initial.theta_hat, dtype=float)
    state = State("theta_hat", theta0, setup.period, guard="estimate")
    inputs = {"state": 2 * n, "e": p, "J": p * n}
    return Block("gravity_estimator", inputs, {}, equation, state, logged=("theta_hat",))


def monitor(setup: Setup) -> Block:
    """V = ½q̇ᵀMq̇ + ½eᵀK_p e + ½Θ̃ᵀΓ⁻¹Θ̃ on the arm's true state."""
    robot, g = setup.robot, setup.gains
    n, p = robot.n, robot.p
    K_p, Gamma_inv = np.asarray(g.K_p, dtype=float), 1.0 / np.asarray(g.Gamma, dtype=float)

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        q, v, e = u["state"][:n], u["state"][n:], u["e"]
        err = u["theta_hat"] - robot.theta_true
        M = arm(robot, ops).mass_matrix(q)
        V = 0.5 * v @ M @ v + 0.5 * e @ (K_p * e) + 0.5 * err @ (Gamma_inv * err)
        return {"V": np.array([V])}, None

    inputs = {"state": 2 * n, "e": p, "theta_hat": robot.w}
    return Block("kelly_monitor", inputs, {"V": 1}, equation, logged=("V",), true_state=True)


KELLY = Law(
    name="kelly",
    gains=KellyGains,
    blocks=(
        desired_trajectory.declare,
        task_space_reference.declare,
        controller,
        gravity_estimator,
        actuator.declare,
    ),
    monitor=monitor,
    label="saturated PD + adaptive gravity (Kelly et al. 1996)",
    notes={"theta": "(gravity regressor)"},
)
