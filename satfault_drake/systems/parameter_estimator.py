"""The parameter estimate Θ̂: the adaptive law of (2), gated as in (19).

Θ̂̇ = −exp(−K‖ξ‖) Γ Yᵀ s  (19), ``gated``;  Θ̂̇ = −Γ Yᵀ s  (2) otherwise.
The paper prints exp(−K_δ‖ξ‖) in (19); the Lyapunov function of Theorem 1 weighs Θ̃ with
exp(K‖ξ‖), so the gate uses K (PAPER.md 4.2). In the sampled model Θ̂ is updated by forward
Euler at the period. Inputs: ``Y`` (n·w), ``s`` (n), and ``xi`` (n) when gated. Output:
``theta_hat`` (w), the state, bounded by the run guard (limits.max_estimate).
"""

from __future__ import annotations

import numpy as np

from satfault_drake.systems.block import Block, Setup, State


def declare(setup: Setup, gated: bool = True) -> Block:
    """Θ̂̇ of (19) when ``gated``, of (2) otherwise (see the module docstring); its gains:
    Γ, and K when gated."""
    robot, g = setup.robot, setup.gains
    assert robot is not None
    n, w = robot.n, robot.w
    Gamma = np.asarray(g.Gamma, dtype=float)
    K = float(g.K) if gated else 0.0

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        rate = -Gamma * (u["Y"].reshape(n, w).T @ u["s"])
        if gated:
            rate = rate * ops.exp(-K * ops.norm(u["xi"]))
        return {}, rate

    inputs = {"Y": n * w, "s": n} | ({"xi": n} if gated else {})
    theta0 = np.asarray(setup.scenario.initial.theta_hat)
    state = State("theta_hat", theta0, setup.period, guard="estimate")
    return Block("parameter_estimator", inputs, {}, equation, state, logged=("theta_hat",))
