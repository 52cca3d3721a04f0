"""The desired task-space trajectory X^d(t) and its derivatives (paper section 4)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from satfault_drake.scenario import TrajectoryConfig
from satfault_drake.systems._common import declare_cached


class DesiredTrajectory(LeafSystem):
    """X^d(t) = c + r t + a ⊙ sin(ω t + φ), with Ẋ^d and Ẍ^d in closed form.

    The paper's X^d = [1.2 + 0.5 sin(0.3t), 1 + 0.3 cos(0.3t)] is c = [1.2, 1], a = [0.5, 0.3],
    ω = [0.3, 0.3], φ = [0, π/2]; the Touch's ramp is a = 0 with a rate r.
    Outputs: ``x_d``, ``xd_dot``, ``xd_ddot`` (each p).
    """

    def __init__(self, config: TrajectoryConfig) -> None:
        super().__init__()
        self._c = np.asarray(config.center, dtype=float)
        self._r = np.asarray(config.rate, dtype=float)
        self._a = np.asarray(config.amplitude, dtype=float)
        self._w = np.asarray(config.frequency, dtype=float)
        self._phi = np.asarray(config.phase, dtype=float)
        p = self._c.size
        entry = declare_cached(
            self,
            "X^d and derivatives",
            lambda c: self.evaluate(c.get_time()),
            {self.time_ticket()},
        )
        self._eval = entry.Eval
        cached = {entry.ticket()}
        self._x_port = self.DeclareVectorOutputPort("x_d", p, self._calc_x, cached)
        self._xd_port = self.DeclareVectorOutputPort("xd_dot", p, self._calc_xd, cached)
        self._xdd_port = self.DeclareVectorOutputPort("xd_ddot", p, self._calc_xdd, cached)

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X^d, Ẋ^d, Ẍ^d) at time t."""
        arg = self._w * t + self._phi
        s, c = np.sin(arg), np.cos(arg)
        x = self._c + self._r * t + self._a * s
        xd = self._r + self._a * self._w * c
        xdd = -self._a * self._w**2 * s
        return x, xd, xdd

    def _calc_x(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self._eval(context)[0])

    def _calc_xd(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self._eval(context)[1])

    def _calc_xdd(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self._eval(context)[2])
