"""The actuator with saturation and partial loss of effectiveness, eqs. (3)-(4).

τ_applied = sat((1 − δ) ⊙ τᵖ), sat_i clamping to ±ū_i; ū_i = ∞ means no saturation. The fault
δ acts from ``fault_onset`` on (δ = 0 before it), so a fault can appear mid-run. With a later
onset a flag is raised by a timed event at exactly the onset (a :class:`Switch`, exposed on
``fault_active``), so the integrator stops there instead of stepping across the switch and the
output never depends on time (it is recomputed only when its input changes, which keeps the
sampled-data plant free of block evaluations between samples).
Input: ``tau_cmd`` τᵖ (n). Output: ``tau_applied`` (n).
"""

from __future__ import annotations

import numpy as np

from satfault_drake.systems.block import Block, Setup, Switch


def declare(setup: Setup) -> Block:
    """τ_applied = sat((1 − δ) ⊙ τᵖ) (3)-(4) (see the module docstring)."""
    actuator = setup.scenario.actuator
    u_max = np.asarray(actuator.u_max, dtype=float)
    delta = np.asarray(actuator.delta, dtype=float)
    onset, n = float(actuator.fault_onset), u_max.size

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        acting = delta if x is None else x[0] * delta  # x = [fault flag] with a later onset
        return {"tau_applied": ops.clip((1.0 - acting) * u["tau_cmd"], -u_max, u_max)}, None

    switch = Switch("fault_active", onset) if onset > 0.0 else None
    logged = ("tau_applied",)
    return Block("actuator", {"tau_cmd": n}, {"tau_applied": n}, equation, switch, logged=logged)
