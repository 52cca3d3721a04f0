"""The fault estimate δ̂: the adaptive law (18), projected onto [0, δ̂_max]."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context

from satfault_drake.systems._common import EstimatorSystem


class FaultEstimator(EstimatorSystem):
    """δ̂̇ = −exp(−K_δ‖ξ‖) Γ_δ (τᵖ ⊙ s)  (18), projected onto [0, δ̂_max].

    The paper leaves δ̂ unbounded, but τᵖ = τ* ⊘ (1 − δ̂) explodes as δ̂ → 1 (NOTES.md 4.4). The
    projection stops a component at a bound when its rate points outwards, which only lowers
    V̇ of Theorem 1 while the true δ lies in [0, δ̂_max]. In the sampled model the Euler update is
    clipped to the interval.
    Inputs: ``tau_cmd`` τᵖ (n), ``s`` (n), ``xi`` (n). Output: ``delta_hat`` (n), the state.
    """

    def __init__(
        self,
        n: int,
        Gamma_delta: np.ndarray,
        K_delta: float,
        delta_hat_max: float,
        delta0: np.ndarray,
        period: float | None = None,
    ) -> None:
        super().__init__(n, period)
        self._Gamma = np.asarray(Gamma_delta, dtype=float)
        self._K_delta = float(K_delta)
        self._max = float(delta_hat_max)
        self._tau_port = self.DeclareVectorInputPort("tau_cmd", n)
        self._s_port = self.DeclareVectorInputPort("s", n)
        self._xi_port = self.DeclareVectorInputPort("xi", n)
        self._declare_state("delta_hat", delta0)

    def rate(self, context: Context, x: np.ndarray) -> np.ndarray:
        gate = np.exp(-self._K_delta * np.linalg.norm(self._xi_port.Eval(context)))
        rate = -gate * self._Gamma * (self._tau_port.Eval(context) * self._s_port.Eval(context))
        outward = ((x <= 0.0) & (rate < 0.0)) | ((x >= self._max) & (rate > 0.0))
        rate[outward] = 0.0
        return rate

    def post_update(self, x: np.ndarray) -> np.ndarray:
        return np.clip(x, 0.0, self._max)
