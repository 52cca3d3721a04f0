"""The bumpless-transfer compensation filter ξ of eq. (15).

ξ̇ = −K_ξ ξ + Ū,  Ū_i = max(|τᵖ_i| − ū_i, 0)  (15). Ū compares the controller's command |τᵖ|
with ū, as printed (PAPER.md 4.7); ū_i = ∞ gives Ū_i = 0.
Input: ``tau_cmd`` τᵖ (n). Output: ``xi`` (n), the state.
"""

from __future__ import annotations

import numpy as np

from satfault_drake.systems.block import Block, Setup, State


def declare(setup: Setup) -> Block:
    """ξ̇ = −K_ξ ξ + Ū (15), the ξ filter of the proposed law."""
    K_xi = np.asarray(setup.gains.K_xi, dtype=float)
    u_max = np.asarray(setup.scenario.actuator.u_max, dtype=float)

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        return {}, -K_xi * x + ops.excess(u["tau_cmd"], u_max)

    xi0 = np.asarray(setup.scenario.initial.xi)
    state = State("xi", xi0, setup.period, guard="estimate")
    inputs = {"tau_cmd": u_max.size}
    return Block("bumpless_transfer_filter", inputs, {}, equation, state, logged=("xi",))
