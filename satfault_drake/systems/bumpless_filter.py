"""The bumpless-transfer compensation filter ξ of eq. (15)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context

from satfault_drake.systems._common import EstimatorSystem


class BumplessTransferFilter(EstimatorSystem):
    """ξ̇ = −K_ξ ξ + Ū,  Ū_i = max(|τᵖ_i| − ū_i, 0)  (15).

    Ū compares the controller's command |τᵖ| with ū, as printed (NOTES.md 4.7); ū_i = ∞ gives
    Ū_i = 0. Input: ``tau_cmd`` τᵖ (n). Output: ``xi`` (n), the state.
    """

    def __init__(
        self,
        n: int,
        K_xi: np.ndarray,
        u_max: np.ndarray,
        xi0: np.ndarray,
        period: float | None = None,
    ) -> None:
        super().__init__(n, period)
        self._K_xi = np.asarray(K_xi, dtype=float)
        self._u_max = np.asarray(u_max, dtype=float)
        self._tau_port = self.DeclareVectorInputPort("tau_cmd", n)
        self._declare_state("xi", xi0)

    def rate(self, context: Context, x: np.ndarray) -> np.ndarray:
        excess = np.maximum(np.abs(self._tau_port.Eval(context)) - self._u_max, 0.0)
        return -self._K_xi * x + excess
