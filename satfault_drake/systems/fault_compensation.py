"""Fault compensation (16): the command τᵖ with (1 − δ̂) ⊙ τᵖ = τ*.

τᵖ = τ* ⊘ (1 − δ̂), element-wise. Inputs: ``tau_star`` (n), ``delta_hat`` (n). Output:
``tau_cmd`` τᵖ (n).
"""

from __future__ import annotations

from satfault_drake.systems.block import Block, Setup


def declare(setup: Setup) -> Block:
    """τᵖ = τ* ⊘ (1 − δ̂) (16)."""
    assert setup.robot is not None
    n = setup.robot.n

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        return {"tau_cmd": u["tau_star"] / (1.0 - u["delta_hat"])}, None

    inputs = {"tau_star": n, "delta_hat": n}
    return Block("fault_compensation", inputs, {"tau_cmd": n}, equation, logged=("tau_cmd",))
