"""The regressor block: Y(q, q̇, q̇r, q̈r) of Property 2, with M q̈r + C q̇r + G = YΘ.

The regressor itself is the robot layer's (:class:`satfault_drake.robot.Regressor`); the block
shares it between the controller (17) (the term YΘ̂) and the estimator (19) (the term Yᵀs).
Inputs: ``state`` (q, q̇), ``qr_dot``, ``qr_ddot`` (n). Output: ``Y`` (n×w, row-major).
"""

from __future__ import annotations

from satfault_drake.robot import arm
from satfault_drake.systems.block import Block, Setup


def declare(setup: Setup) -> Block:
    """The regressor block (see the module docstring)."""
    robot = setup.robot
    assert robot is not None
    n = robot.n

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        q, v = u["state"][:n], u["state"][n:]
        return {"Y": arm(robot, ops).Y(q, v, u["qr_dot"], u["qr_ddot"]).ravel()}, None

    inputs = {"state": 2 * n, "qr_dot": n, "qr_ddot": n}
    return Block("regressor", inputs, {"Y": n * robot.w}, equation)
