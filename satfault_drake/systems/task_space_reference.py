"""The task-space reference of law (2): e, ė, q̇r, q̈r and the filtered error s.

e = h(q) − X^d, ė = J q̇ − Ẋ^d, q̇r = J⁺(Ẋ^d − λe), s = q̇ − q̇r (paper, below (2)). q̈r is the
exact derivative of q̇r by default, J⁺(Ẍ^d − λė) + J̇⁺(Ẋ^d − λe), which the proof of Theorem 1
needs (ṡ = q̈ − q̈r); ``qr_ddot: paper`` gives the printed J⁺(Ẍ^d − λė) (PAPER.md 4.1).
``damping`` ρ > 0 uses the damped least-squares J⁺ = Jᵀ(JJᵀ + ρ²I)⁻¹, bounded through a
singular configuration. The math is the robot layer's (:meth:`RobotModel.reference`; in the
C++ form h, J, J̇, J⁻¹ and q̇r are evaluated once per evaluation, in stages).
Inputs: ``state`` (q, q̇), ``x_d``, ``xd_dot``, ``xd_ddot``. Outputs: ``x``, ``e``, ``e_dot``,
``s``, ``qr_dot``, ``qr_ddot`` and ``J`` (p×n, row-major), all computed once per context.
"""

from __future__ import annotations

import numpy as np

from satfault_drake.robot import arm
from satfault_drake.systems.block import Block, Setup


def declare(setup: Setup) -> Block:
    """The reference block (see the module docstring)."""
    controller, robot = setup.scenario.controller, setup.robot
    assert robot is not None
    n, p = robot.n, robot.p
    lam = np.asarray(setup.gains.lam, dtype=float)
    exact, damping = controller.qr_ddot == "exact", float(controller.damping)
    outputs = dict(x=p, e=p, e_dot=p, s=n, qr_dot=n, qr_ddot=n, J=p * n)

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        q, v = u["state"][:n], u["state"][n:]
        xd = (u["x_d"], u["xd_dot"], u["xd_ddot"])
        out = arm(robot, ops).reference(q, v, *xd, lam, exact, damping)
        return {k: np.asarray(out[k]).ravel() for k in outputs}, None

    inputs = {"state": 2 * n, "x_d": p, "xd_dot": p, "xd_ddot": p}
    logged = ("x", "e", "s")
    return Block("task_space_reference", inputs, outputs, equation, logged=logged)
