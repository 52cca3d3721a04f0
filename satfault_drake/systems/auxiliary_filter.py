"""The auxiliary filter ξ of prior work, eq. (5).

With Δτ = sat(τᵖ) − τᵖ:  ξ̇ = −K_ξ ξ − (|sᵀΔτ| + ½‖Δτ‖²)/‖ξ‖² ξ + Δτ  if ‖ξ‖ > ν,  ξ̇ = 0
otherwise. Implemented as printed: from ξ(0) = 0 the state never leaves 0, which is the paper's
point about (5) (PAPER.md 4.6). Inputs: ``tau_cmd`` τᵖ (n), ``s`` (n). Output: ``xi`` (n).
"""

from __future__ import annotations

import numpy as np

from satfault_drake.systems.block import Block, Setup, State


def declare(setup: Setup) -> Block:
    """ξ̇ of (5), the ξ filter of law (6)."""
    K_xi = np.asarray(setup.gains.K_xi, dtype=float)
    u_max = np.asarray(setup.scenario.actuator.u_max, dtype=float)
    nu = float(setup.scenario.controller.nu)

    def equation(ops, u, xi, t):  # noqa: ANN001, ANN202
        norm = ops.norm(xi)

        def moving() -> np.ndarray:
            d_tau = ops.clip(u["tau_cmd"], -u_max, u_max) - u["tau_cmd"]
            gain = (abs(u["s"] @ d_tau) + 0.5 * (d_tau @ d_tau)) / norm**2
            return -K_xi * xi - gain * xi + d_tau

        return {}, ops.if_else(norm <= nu, 0.0 * xi, moving)

    xi0 = np.asarray(setup.scenario.initial.xi)
    state = State("xi", xi0, setup.period, guard="estimate")
    n = u_max.size
    inputs = {"tau_cmd": n, "s": n}
    return Block("auxiliary_filter", inputs, {}, equation, state, logged=("xi",))
