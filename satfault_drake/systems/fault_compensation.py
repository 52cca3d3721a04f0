"""Fault compensation (16): the command τᵖ with (1 − δ̂) ⊙ τᵖ = τ*."""

from __future__ import annotations

from pydrake.systems.framework import BasicVector, Context, LeafSystem


class FaultCompensation(LeafSystem):
    """τᵖ = τ* ⊘ (1 − δ̂)  (16), element-wise.

    Inputs: ``tau_star`` (n), ``delta_hat`` (n). Output: ``tau_cmd`` τᵖ (n).
    """

    def __init__(self, n: int) -> None:
        super().__init__()
        self._tau_port = self.DeclareVectorInputPort("tau_star", n)
        self._delta_port = self.DeclareVectorInputPort("delta_hat", n)
        inputs = {self.input_port_ticket(p.get_index()) for p in (self._tau_port, self._delta_port)}
        self._cmd_port = self.DeclareVectorOutputPort("tau_cmd", n, self._calc, inputs)

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._tau_port.Eval(context) / (1.0 - self._delta_port.Eval(context)))
