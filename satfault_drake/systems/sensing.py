"""The device's sensing: encoders sampled at the servo rate, and a velocity estimate.

The paper's experiment (section 5) measures q with the Touch's encoders at its 1 kHz servo
loop and has no tachometer; this block gives the controller what such a device gives it, in
place of the plant's (q, q̇):

    q̃ = Δ ⊙ ⌊q ⊘ Δ + ½⌋,  Δ_i = 2π / counts_i            (encoder quantization; Δ_i = 0: q)
    d[k] = (q̃[k] − q̃[k−1]) / T                             (differentiated positions)
    v̂[k] = v̂[k−1] + α (d[k] − v̂[k−1]),  α = 1 − e^{−2π f_c T}   (first-order low-pass)

with T the servo period (``time_model.period``, the controller's sample period) and f_c the
cut-off; ``order: 2`` cascades two such sections (critically damped). α is the exact
discretization of 1/(1 + s/(2π f_c)) for a held input; f_c = ∞ gives α = 1, the raw
difference. The block is sampled where the controller samples (every t_k = kT): its outputs at
t_k use q(t_k) and the state of t_{k−1}, so the controller's sample at t_k sees (q̃[k], v̂[k])
with no extra delay; the state [q̃[k−1], v̂ sections] is a difference equation updated at t_k.
``velocity: exact`` passes the plant's q̇ unfiltered (no state). The plant, the monitor and the
log keep the true (q, q̇).
Input: ``state`` (q, q̇) (2n). Output: ``measured_state`` (q̃, v̂) (2n).
"""

from __future__ import annotations

import math

import numpy as np

from satfault_drake.ops import NUMERIC
from satfault_drake.scenario import SensingConfig
from satfault_drake.systems.block import Block, Setup, State


def encoder_steps(sensing: SensingConfig) -> np.ndarray:
    """The quantization step Δ_i = 2π / counts_i of each joint [rad] (0 for an exact q)."""
    counts = np.asarray(sensing.counts_per_revolution, dtype=float)
    return np.where(counts > 0, 2.0 * math.pi / np.where(counts > 0, counts, 1.0), 0.0)


def filter_gain(sensing: SensingConfig, period: float) -> float:
    """α = 1 − exp(−2π f_c T) of each first-order section."""
    return 1.0 - math.exp(-2.0 * math.pi * sensing.cutoff_hz * period)


def declare(setup: Setup) -> Block:
    """q̃ and v̂ as the device measures them (see the module docstring)."""
    sensing, initial = setup.scenario.sensing, setup.scenario.initial
    assert sensing is not None
    time_model = setup.scenario.time_model
    n, T = len(initial.q), float(time_model.period)
    step, alpha, order = encoder_steps(sensing), filter_gain(sensing, T), int(sensing.order)
    inputs, outputs = {"state": 2 * n}, {"measured_state": 2 * n}

    if sensing.velocity == "exact":

        def passing(ops, u, x, t):  # noqa: ANN001, ANN202
            q, v = u["state"][:n], u["state"][n:]
            return {"measured_state": np.concatenate([ops.quantize(q, step), v])}, None

        return Block("sensing", inputs, outputs, passing, true_state=True, apart=True)

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        q_meas = ops.quantize(u["state"][:n], step)
        sections, value = [], (q_meas - x[:n]) / T
        for k in range(order):
            previous = x[n * (k + 1) : n * (k + 2)]
            value = previous + alpha * (value - previous)
            sections.append(value)
        return {"measured_state": np.concatenate([q_meas, value])}, np.concatenate(
            [q_meas, *sections]
        )

    q0 = NUMERIC.quantize(np.asarray(initial.q, dtype=float), step)
    start = np.concatenate([q0, np.zeros(n * order)])  # q̃[−1] = q̃(0): v̂ starts at 0
    state = State("sensing_memory", start, T, difference=True)
    return Block("sensing", inputs, outputs, equation, state, true_state=True, apart=True)
