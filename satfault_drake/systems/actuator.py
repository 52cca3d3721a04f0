"""The actuator with saturation and partial loss of effectiveness, eqs. (3)-(4)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, EventStatus, LeafSystem


class SaturatingFaultyActuator(LeafSystem):
    """τ_applied = sat((1 − δ) ⊙ τᵖ), sat_i clamping to ±ū_i  (3)-(4).

    ū_i = ∞ means no saturation. The fault δ acts from ``fault_onset`` on (δ = 0 before it), so a
    fault can appear mid-run. With a later onset a discrete flag is raised by a timed event at
    exactly the onset, so the integrator stops there instead of stepping across the switch and
    the output never depends on time (it is recomputed only when its input changes, which keeps
    the sampled-data plant free of Python calls between samples).
    Input: ``tau_cmd`` τᵖ (n). Output: ``tau_applied`` (n).
    """

    def __init__(
        self,
        u_max: np.ndarray,
        delta: np.ndarray,
        fault_onset: float = 0.0,
    ) -> None:
        super().__init__()
        self._u_max = np.asarray(u_max, dtype=float)
        self._delta = np.asarray(delta, dtype=float)
        n = self._u_max.size
        self._tau_port = self.DeclareVectorInputPort("tau_cmd", n)
        prerequisites = {self.input_port_ticket(self._tau_port.get_index())}
        self._onset = float(fault_onset)
        self._flag = None
        if self._onset > 0.0:
            self._flag = self.DeclareDiscreteState(1)
            # A periodic event whose period is far beyond any run fires once, at the onset.
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=1e9 * max(self._onset, 1.0),
                offset_sec=self._onset,
                update=self._raise_flag,
            )
            prerequisites.add(self.discrete_state_ticket(self._flag))
            self._active_port = self.DeclareStateOutputPort("fault_active", self._flag)
        self._out_port = self.DeclareVectorOutputPort("tau_applied", n, self._calc, prerequisites)

    def delta_at(self, context: Context) -> np.ndarray:
        """The δ acting now."""
        if self._flag is None or context.get_discrete_state(self._flag).GetAtIndex(0) > 0.5:
            return self._delta
        return np.zeros_like(self._delta)

    def apply(self, tau_cmd: np.ndarray, delta: np.ndarray) -> np.ndarray:
        return np.clip((1.0 - delta) * tau_cmd, -self._u_max, self._u_max)

    def _raise_flag(self, context: Context, xd: DiscreteValues) -> EventStatus:
        xd.get_mutable_vector(self._flag).SetAtIndex(0, 1.0)
        return EventStatus.Succeeded()

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.apply(self._tau_port.Eval(context), self.delta_at(context)))
