"""The parameter estimate Θ̂: the adaptive law of (2), gated as in (19)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context

from satfault_drake.systems._common import EstimatorSystem


class ParameterEstimator(EstimatorSystem):
    """Θ̂̇ = −exp(−K‖ξ‖) Γ Yᵀ s  (19);  with ``gated=False``, Θ̂̇ = −Γ Yᵀ s  (2).

    The paper prints exp(−K_δ‖ξ‖) in (19); the Lyapunov function of Theorem 1 weighs Θ̃ with
    exp(K‖ξ‖), so the gate uses K (NOTES.md 4.2).
    Inputs: ``Y`` (n·w), ``s`` (n), and ``xi`` (n) when gated. Output: ``theta_hat`` (w), the state.
    """

    def __init__(
        self,
        n: int,
        w: int,
        Gamma: np.ndarray,
        theta0: np.ndarray,
        gated: bool = False,
        K: float = 0.0,
        period: float | None = None,
    ) -> None:
        super().__init__(w, period)
        self._n, self._w = n, w
        self._Gamma = np.asarray(Gamma, dtype=float)
        self._K = float(K)
        self._Y_port = self.DeclareVectorInputPort("Y", n * w)
        self._s_port = self.DeclareVectorInputPort("s", n)
        self._xi_port = self.DeclareVectorInputPort("xi", n) if gated else None
        self._declare_state("theta_hat", theta0)

    def rate(self, context: Context, x: np.ndarray) -> np.ndarray:
        Y = self._Y_port.Eval(context).reshape(self._n, self._w)
        rate = -self._Gamma * (Y.T @ self._s_port.Eval(context))
        if self._xi_port is not None:
            rate *= np.exp(-self._K * np.linalg.norm(self._xi_port.Eval(context)))
        return rate
