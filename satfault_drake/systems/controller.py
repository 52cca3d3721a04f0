"""The control law τ*: eq. (17) of the proposed scheme, and the prior laws (2) and (6).

* ``xi=None``, law (2):          τ = YΘ̂ − K_s s − JᵀK_J J s
* ``xi="linear"``, law (6):      τᵖ = YΘ̂ − JᵀK_J J s − K_s s + K_P ξ
* ``xi="switched"``, (17):       τ* = YΘ̂ − K_s s − JᵀK_J J s + K_P ξ ⊙ sgn(s)

sgn(0) = 0 (PAPER.md 4.5); ``sign_function: tanh`` replaces sgn(s) by tanh(s/ε).
Inputs: ``Y`` (n·w), ``theta_hat`` (w), ``s`` (n), ``J`` (p·n), and ``xi`` (n) with a ξ term.
Output: ``tau_star`` (n); for laws (2) and (6) it is τᵖ itself. Each law of
:mod:`satfault_drake.laws` names its form.
"""

from __future__ import annotations

import numpy as np

from satfault_drake.systems.block import Block, Setup

# The ξ term of the law: none (2), K_P ξ (6), K_P ξ ⊙ sgn(s) (17).
XI_TERMS = (None, "linear", "switched")


def declare(setup: Setup, xi: str | None = "switched") -> Block:
    """The controller with the ξ term ``xi`` (one of :data:`XI_TERMS`, see the module
    docstring); its gains: K_s, K_J, and K_P with a ξ term."""
    if xi not in XI_TERMS:
        raise ValueError(f"xi must be one of {XI_TERMS}, got {xi!r}")
    controller, g, robot = setup.scenario.controller, setup.gains, setup.robot
    assert robot is not None
    n, p, w = robot.n, robot.p, robot.w
    K_s, K_J = (np.asarray(k, dtype=float) for k in (g.K_s, g.K_J))
    K_P = np.asarray(g.K_P, dtype=float) if xi is not None else None
    tanh = controller.sign_function == "tanh"

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        Y, J, s = u["Y"].reshape(n, w), u["J"].reshape(p, n), u["s"]
        tau = Y @ u["theta_hat"] - K_s * s - J.T @ (K_J * (J @ s))
        if xi == "linear":
            tau = tau + K_P * u["xi"]
        elif xi == "switched":
            switching = ops.tanh(s / controller.tanh_epsilon) if tanh else ops.sign(s)
            tau = tau + K_P * u["xi"] * switching
        return {"tau_star": tau}, None

    inputs = {"Y": n * w, "theta_hat": w, "s": n, "J": p * n}
    return Block(
        "controller", inputs | ({"xi": n} if xi is not None else {}), {"tau_star": n}, equation
    )
