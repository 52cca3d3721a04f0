"""The desired task-space trajectory X^d(t) and its derivatives (paper section 4).

X^d(t) = c + r t + a ⊙ sin(ω t + φ) (+ the harmonics, a finite Fourier series), with Ẋ^d
and Ẍ^d in closed form. The paper's
X^d = [1.2 + 0.5 sin(0.3t), 1 + 0.3 cos(0.3t)] is c = [1.2, 1], a = [0.5, 0.3], ω = [0.3, 0.3],
φ = [0, π/2]; the Touch's ramp is a = 0 with a rate r.
Outputs: ``x_d``, ``xd_dot``, ``xd_ddot`` (each p).
"""

from __future__ import annotations

import numpy as np

from satfault_drake.scenario import TrajectoryConfig
from satfault_drake.systems.block import Block, Setup


def trajectory_arrays(config: TrajectoryConfig) -> tuple[np.ndarray, ...]:
    """(c, r, a, ω, φ) of the trajectory as arrays.

    a, ω, φ have one entry per task axis, or, with ``harmonics``, one column per sinusoid
    (p × (1 + number of harmonics)), the first column the trajectory's own sinusoid.
    """
    fields = (config.center, config.rate, config.amplitude, config.frequency, config.phase)
    c, r, a, w, phi = (np.asarray(f, dtype=float) for f in fields)
    if not config.harmonics:
        return c, r, a, w, phi
    terms = [(h.amplitude, h.frequency, h.phase) for h in config.harmonics]
    a, w, phi = (
        np.column_stack([first, *(np.asarray(term[k], dtype=float) for term in terms)])
        for k, first in enumerate((a, w, phi))
    )
    return c, r, a, w, phi


def desired(
    t: float, c: np.ndarray, r: np.ndarray, a: np.ndarray, w: np.ndarray, phi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X^d, Ẋ^d, Ẍ^d) at time t (a number, or a symbolic time).

    X^d = c + r t + Σ_k a_k ⊙ sin(ω_k t + φ_k): a, ω, φ of shape (p,) are one sinusoid,
    of shape (p, K) K of them (a finite Fourier series, summed over the columns).
    """
    arg = w * t + phi
    s, co = np.sin(arg), np.cos(arg)
    x, xd, xdd = a * s, a * w * co, -a * w**2 * s
    if a.ndim == 2:
        x, xd, xdd = (term.sum(axis=1) for term in (x, xd, xdd))
    return c + r * t + x, r + xd, xdd


def declare(setup: Setup) -> Block:
    """The block of X^d(t) (see the module docstring)."""
    arrays = trajectory_arrays(setup.scenario.trajectory)
    p = arrays[0].size

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        return dict(zip(("x_d", "xd_dot", "xd_ddot"), desired(t, *arrays), strict=True)), None

    outputs = {"x_d": p, "xd_dot": p, "xd_ddot": p}
    return Block("desired_trajectory", {}, outputs, equation, time=True, logged=("x_d",))
