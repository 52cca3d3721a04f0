"""The command as the device sends it: one servo period late, through the DAC.

The controller's command τᵖ is sampled at each t_k = kT (the zero-order hold of the sampled
time model, its input ``tau_held``) and reaches the actuator (3)-(4) as

    τ_sent(t) = Q(τᵖ(t_{k−d})) on [t_k, t_{k+1}),  Q(τ) = Δ ⊙ ⌊τ ⊘ Δ + ½⌋,  Δ_i = 2ū_i / 2^bits

with d ∈ {0, 1} the computation delay in servo periods and Q the DAC's quantization over its
range ±ū_i (``dac_bits: 0``: none). With d = 1 the block is a one-sample register updated at
t_k from the hold's value before the hold's own update, τᵖ(t_{k−1}) (Drake computes every
discrete update at t_k from the state before t_k), and it sends 0 until t_1 = T; with d = 0 it
only quantizes the held command. Its output never depends on the controller between samples.
Input: ``tau_held`` (n). Output: ``tau_sent`` (n).
"""

from __future__ import annotations

import numpy as np

from satfault_drake.scenario import ActuationConfig, ActuatorConfig
from satfault_drake.systems.block import Block, Setup, State


def dac_steps(actuation: ActuationConfig, actuator: ActuatorConfig) -> np.ndarray:
    """Δ_i = 2ū_i / 2^bits of each joint [N m] (0 without a DAC quantization)."""
    u_max = np.asarray(actuator.u_max, dtype=float)
    if actuation.dac_bits == 0:
        return np.zeros(u_max.size)
    return 2.0 * u_max / 2.0**actuation.dac_bits


def declare(setup: Setup) -> Block:
    """τ_sent: the held command, d periods late, quantized (see the module docstring)."""
    actuation, actuator = setup.scenario.actuation, setup.scenario.actuator
    assert actuation is not None
    time_model = setup.scenario.time_model
    step = dac_steps(actuation, actuator)
    n = step.size

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        sent = ops.quantize(u["tau_held"], step)
        return ({}, sent) if actuation.delay_periods else ({"tau_sent": sent}, None)

    if actuation.delay_periods == 0:
        return Block("actuation", {"tau_held": n}, {"tau_sent": n}, equation, apart=True)
    state = State("tau_sent", np.zeros(n), float(time_model.period), difference=True)
    return Block("actuation", {"tau_held": n}, {}, equation, state, apart=True)
