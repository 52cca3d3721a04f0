"""The control law τ*: eq. (17) of the proposed scheme, and the prior laws (2) and (6)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

FORMS = ("ideal", "aux", "proposed")


class Controller(LeafSystem):
    """τ* from the regressor, the estimates and the filtered error.

    * ``ideal``, law (2):    τ = YΘ̂ − K_s s − JᵀK_J J s
    * ``aux``, law (6):      τᵖ = YΘ̂ − JᵀK_J J s − K_s s + K_P ξ
    * ``proposed``, (17):    τ* = YΘ̂ − K_s s − JᵀK_J J s + K_P ξ ⊙ sgn(s)

    sgn(0) = 0 (NOTES.md 4.5); ``sign_function="tanh"`` replaces sgn(s) by tanh(s/ε).
    Inputs: ``Y`` (n·w), ``theta_hat`` (w), ``s`` (n), ``J`` (p·n), and ``xi`` (n) for the aux
    and proposed forms. Output: ``tau_star`` (n); for the ideal and aux forms it is τᵖ itself.
    """

    def __init__(
        self,
        form: str,
        n: int,
        p: int,
        w: int,
        K_s: np.ndarray,
        K_J: np.ndarray,
        K_P: np.ndarray | None = None,
        sign_function: str = "sgn",
        tanh_epsilon: float = 0.01,
    ) -> None:
        super().__init__()
        if form not in FORMS:
            raise ValueError(f"form must be one of {FORMS}, got {form!r}")
        self._form = form
        self._n, self._p, self._w = n, p, w
        self._K_s = np.asarray(K_s, dtype=float)
        self._K_J = np.asarray(K_J, dtype=float)
        self._K_P = None if K_P is None else np.asarray(K_P, dtype=float)
        self._tanh = sign_function == "tanh"
        self._eps = tanh_epsilon
        self._Y_port = self.DeclareVectorInputPort("Y", n * w)
        self._theta_port = self.DeclareVectorInputPort("theta_hat", w)
        self._s_port = self.DeclareVectorInputPort("s", n)
        self._J_port = self.DeclareVectorInputPort("J", p * n)
        ports = [self._Y_port, self._theta_port, self._s_port, self._J_port]
        self._xi_port = None
        if form != "ideal":
            self._xi_port = self.DeclareVectorInputPort("xi", n)
            ports.append(self._xi_port)
        inputs = {self.input_port_ticket(port.get_index()) for port in ports}
        self._tau_port = self.DeclareVectorOutputPort("tau_star", n, self._calc_tau, inputs)

    def switching(self, s: np.ndarray) -> np.ndarray:
        """sgn(s), or tanh(s/ε) for the smooth variant."""
        return np.tanh(s / self._eps) if self._tanh else np.sign(s)

    def law(
        self,
        Y: np.ndarray,
        theta_hat: np.ndarray,
        s: np.ndarray,
        J: np.ndarray,
        xi: np.ndarray | None,
    ) -> np.ndarray:
        """The law's torque for given signals (Y is n×w, J is p×n)."""
        tau = Y @ theta_hat - self._K_s * s - J.T @ (self._K_J * (J @ s))
        if self._form == "aux":
            tau += self._K_P * xi
        elif self._form == "proposed":
            tau += self._K_P * xi * self.switching(s)
        return tau

    def _calc_tau(self, context: Context, output: BasicVector) -> None:
        n, p, w = self._n, self._p, self._w
        xi = None if self._xi_port is None else self._xi_port.Eval(context)
        output.SetFromVector(
            self.law(
                self._Y_port.Eval(context).reshape(n, w),
                self._theta_port.Eval(context),
                self._s_port.Eval(context),
                self._J_port.Eval(context).reshape(p, n),
                xi,
            )
        )
