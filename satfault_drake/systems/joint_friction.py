"""Joint friction on the plant: viscous plus regularized Coulomb friction.

    τ_f = −(b ⊙ q̇ + F_c ⊙ tanh(q̇ ⊘ v_s))

per joint, with b the viscous coefficients, F_c the Coulomb torques and v_s the
regularization velocity (tanh(q̇/v_s) → sgn(q̇) as v_s → 0; at |q̇| = v_s the Coulomb term is
76 % of F_c). It enters the plant as generalized forces (MultibodyPlant's applied generalized
force input), which the controller does not model: to the controller it is an unmodelled
disturbance of the arm's dynamics.
Input: ``state`` (q, q̇) (2n), the plant's. Output: ``friction_torque`` τ_f (n).
"""

from __future__ import annotations

import numpy as np

from satfault_drake.systems.block import Block, Setup


def declare(setup: Setup) -> Block:
    """τ_f = −(b ⊙ q̇ + F_c ⊙ tanh(q̇/v_s)) (see the module docstring)."""
    friction = setup.scenario.friction
    assert friction is not None
    b = np.asarray(friction.viscous, dtype=float)
    F_c = np.asarray(friction.coulomb, dtype=float)
    v_s, n = float(friction.velocity_scale), b.size

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        v = u["state"][n:]
        return {"friction_torque": -(b * v + F_c * ops.tanh(v / v_s))}, None

    outputs = {"friction_torque": n}
    forces = ("friction_torque",)
    return Block(
        "joint_friction", {"state": 2 * n}, outputs, equation, forces=forces, true_state=True
    )
