"""The true task-space position and error, for the log when the controller sees measurements.

x = h(q), e = x − X^d, from the plant's true q (the robot layer's kinematics, as in the
task-space reference). With ``sensing:`` the reference block computes e from the measured q̃
(it is the controller's); this block gives the log the arm's true tracking error. Only the
loggers read it, so it is evaluated at the log's samples only.
Inputs: ``state`` (q, q̇), ``x_d``, ``xd_dot``, ``xd_ddot``. Outputs: ``x_true``, ``e_true`` (p).
"""

from __future__ import annotations

import numpy as np

from satfault_drake.robot import arm
from satfault_drake.systems.block import Block, Setup


def declare(setup: Setup) -> Block:
    """x and e of the true q (see the module docstring)."""
    controller, robot = setup.scenario.controller, setup.robot
    assert robot is not None
    n, p = robot.n, robot.p
    lam = np.asarray(setup.gains.lam, dtype=float)

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        q, v = u["state"][:n], u["state"][n:]
        xd = (u["x_d"], u["xd_dot"], u["xd_ddot"])
        out = arm(robot, ops).reference(q, v, *xd, lam, True, float(controller.damping))
        return {"x_true": np.asarray(out["x"]).ravel(), "e_true": np.asarray(out["e"])}, None

    inputs = {"state": 2 * n, "x_d": p, "xd_dot": p, "xd_ddot": p}
    outputs = {"x_true": p, "e_true": p}
    log_as = {"x": "x_true", "e": "e_true"}  # the log's x and e: the arm's true ones
    return Block("task_error", inputs, outputs, equation, true_state=True, log_as=log_as)
