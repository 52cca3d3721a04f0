"""The Lyapunov-like function V of Theorem 1's proof, for monitoring a run.

V = ½sᵀMs + ½e^{K‖ξ‖}Θ̃ᵀΓ⁻¹Θ̃ + ½e^{K_δ‖ξ‖}δ̃ᵀΓ_δ⁻¹δ̃ + ½ξᵀξ (``xi=True, delta=True``). Θ̃ = Θ̂ − Θ
and δ̃ = δ̂ − δ use the true Θ and δ, known in simulation (δ = 0 before the fault onset). For
law (2) (``xi=False, delta=False``) V is ½sᵀMs + ½Θ̃ᵀΓ⁻¹Θ̃, and law (6) (``xi=True``) adds
½ξᵀξ, as in (8). The exponentials may overflow to inf while ξ is large (saturation), and V is
then logged as inf.
Inputs: ``state`` (the true one), ``s``, ``theta_hat``, and ``xi``, ``delta_hat`` where the
law has them. Output: ``V`` (1).
"""

from __future__ import annotations

import numpy as np

from satfault_drake.robot import arm
from satfault_drake.systems.block import Block, Setup


def declare(setup: Setup, xi: bool = True, delta: bool = True) -> Block:
    """V of a law with (or without) ξ and δ̂ (see the module docstring); its gains: Γ, and
    Γ_δ, K, K_δ with δ̂."""
    g, robot, actuator = setup.gains, setup.robot, setup.scenario.actuator
    assert robot is not None
    n = robot.n
    Gamma_inv = 1.0 / np.asarray(g.Gamma, dtype=float)
    if delta:
        Gamma_delta_inv = 1.0 / np.asarray(g.Gamma_delta, dtype=float)
        K, K_delta = float(g.K), float(g.K_delta)
    delta_true, onset = np.asarray(actuator.delta, dtype=float), float(actuator.fault_onset)

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        s, theta_err = u["s"], u["theta_hat"] - robot.theta_true
        V = 0.5 * s @ arm(robot, ops).mass_matrix(u["state"][:n]) @ s
        theta_term = 0.5 * theta_err @ (Gamma_inv * theta_err)
        if xi:
            V = V + 0.5 * u["xi"] @ u["xi"]
        if not delta:
            return {"V": np.array([V + theta_term])}, None
        delta_err = u["delta_hat"] - ops.if_else(t >= onset, delta_true, lambda: 0 * delta_true)
        norm = ops.norm(u["xi"])
        delta_term = 0.5 * delta_err @ (Gamma_delta_inv * delta_err)
        V = V + (ops.gated(theta_term, K * norm) + ops.gated(delta_term, K_delta * norm))
        return {"V": np.array([V])}, None

    inputs = {"state": 2 * n, "s": n, "theta_hat": robot.w}
    inputs |= {"xi": n} if xi else {}
    inputs |= {"delta_hat": n} if delta else {}
    return Block(
        "lyapunov_monitor", inputs, {"V": 1}, equation, time=True, logged=("V",), true_state=True
    )
