"""The fault estimate δ̂: the adaptive law (18), projected onto [0, δ̂_max].

δ̂̇ = −exp(−K_δ‖ξ‖) Γ_δ (τᵖ ⊙ s)  (18). The paper leaves δ̂ unbounded, but τᵖ = τ* ⊘ (1 − δ̂)
explodes as δ̂ → 1 (PAPER.md 4.4). The projection stops a component at a bound when its rate
points outwards, which only lowers V̇ of Theorem 1 while the true δ lies in [0, δ̂_max]. In the
sampled model the Euler update is clipped to the interval.
Inputs: ``tau_cmd`` τᵖ (n), ``s`` (n), ``xi`` (n). Output: ``delta_hat`` (n), the state.
"""

from __future__ import annotations

import numpy as np

from satfault_drake.systems.block import Block, Setup, State


def declare(setup: Setup) -> Block:
    """δ̂̇ of (18), projected onto [0, δ̂_max] (see the module docstring)."""
    initial, g = setup.scenario.initial, setup.gains
    n = len(initial.delta_hat)
    Gamma_delta = np.asarray(g.Gamma_delta, dtype=float)
    K_delta, top = float(g.K_delta), float(setup.scenario.controller.delta_hat_max)

    def equation(ops, u, delta_hat, t):  # noqa: ANN001, ANN202
        gate = ops.exp(-K_delta * ops.norm(u["xi"]))
        rate = -gate * Gamma_delta * (u["tau_cmd"] * u["s"])
        return {}, ops.project(delta_hat, rate, 0.0, top)

    def clip(ops, x):  # noqa: ANN001, ANN202
        return ops.clip(x, np.zeros(n), np.full(n, top))

    x0 = np.asarray(initial.delta_hat)
    state = State("delta_hat", x0, setup.period, clip, guard="finite")
    inputs = {"tau_cmd": n, "s": n, "xi": n}
    return Block("fault_estimator", inputs, {}, equation, state, logged=("delta_hat",))
