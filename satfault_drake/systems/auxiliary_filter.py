"""The auxiliary filter ξ of prior work, eq. (5)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context

from satfault_drake.systems._common import EstimatorSystem


class AuxiliaryFilter(EstimatorSystem):
    """Eq. (5), with Δτ = sat(τᵖ) − τᵖ:

        ξ̇ = −K_ξ ξ − (|sᵀΔτ| + ½‖Δτ‖²)/‖ξ‖² ξ + Δτ   if ‖ξ‖ > ν,    ξ̇ = 0 otherwise.

    Implemented as printed: from ξ(0) = 0 the state never leaves 0, which is the paper's point
    about (5) (NOTES.md 4.6). Inputs: ``tau_cmd`` τᵖ (n), ``s`` (n). Output: ``xi`` (n).
    """

    def __init__(
        self,
        n: int,
        K_xi: np.ndarray,
        u_max: np.ndarray,
        nu: float,
        xi0: np.ndarray,
        period: float | None = None,
    ) -> None:
        super().__init__(n, period)
        self._K_xi = np.asarray(K_xi, dtype=float)
        self._u_max = np.asarray(u_max, dtype=float)
        self._nu = float(nu)
        self._tau_port = self.DeclareVectorInputPort("tau_cmd", n)
        self._s_port = self.DeclareVectorInputPort("s", n)
        self._declare_state("xi", xi0)

    def rate(self, context: Context, x: np.ndarray) -> np.ndarray:
        norm = np.linalg.norm(x)
        if norm <= self._nu:
            return np.zeros_like(x)
        tau = self._tau_port.Eval(context)
        d_tau = np.clip(tau, -self._u_max, self._u_max) - tau
        s = self._s_port.Eval(context)
        gain = (abs(s @ d_tau) + 0.5 * (d_tau @ d_tau)) / norm**2
        return -self._K_xi * x - gain * x + d_tau
