"""A block declared once, and its Python ``LeafSystem`` generated from the declaration.

A block is its equation plus one :class:`Block`: its name (the Drake system's, the diagram's
and the log's), its input and output ports with their sizes, its state, whether it reads time.
The equation is ``equation(ops, u, x, t) -> (outputs, rate)``: ``u`` maps each input port to
its vector, ``x`` is the state (None without one), ``t`` the time (None unless the block reads
it); it returns the computed outputs by port name and ẋ (None without continuous or sampled
state). Written over ``ops`` (``satfault_drake.ops``), the same function gives numbers (here, a
``LeafSystem`` calling it with :data:`NUMERIC`) and symbolic expressions
(:func:`satfault_drake.systems.symbolic.symbolic_system`, evaluated in C++); a later backend
(one ``SymbolicVectorSystem`` of several blocks' composed expressions, say) calls the same
equations on the expressions of the blocks feeding them.

A block module's ``declare(setup)`` makes its :class:`Block` from a :class:`Setup`: the whole
scenario (its config sections, the law's gains) and the arm. That is all a block takes from
the scenario; what the run reads of it is in the declaration too: which of its states the run
guard bounds (:attr:`State.guard`), which of its outputs go into the log
(:attr:`Block.logged`) and which act on the plant as generalized forces
(:attr:`Block.forces`).
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable
from typing import Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiscreteValues,
    EventStatus,
    LeafSystem,
    ValueProducer,
)

from satfault_drake.ops import NUMERIC
from satfault_drake.robot import RobotModel
from satfault_drake.scenario import Scenario, TimeModelConfig

# How the run guard bounds a state (:attr:`State.guard`): ``estimate`` every entry within
# ``limits.max_estimate``, ``finite`` every entry finite (the run stops as ``diverged``).
GUARDS = ("estimate", "finite")


@dc.dataclass(frozen=True)
class State:
    """A state x: continuous (ẋ = rate), or sampled at ``period`` T by forward Euler,
    x[k+1] = post_update(x[k] + T rate(x[k], u(t_k))), updated at t_k = kT. A ``difference``
    state is a difference equation: the equation's second value is x[k+1] itself."""

    port: str  # the state output port (nothing downstream feeds through to the inputs)
    initial: np.ndarray  # x(0)
    period: float | None = None  # None: continuous
    post_update: Callable | None = None  # (ops, x) -> x applied to x[k+1] (a projection)
    difference: bool = False  # sampled: the equation returns x[k+1], not a rate
    # How the run guard bounds x (one of GUARDS), checked after each log period on every
    # backend; None: not at all beyond the finiteness of the diagram's continuous state.
    guard: str | None = None

    def __post_init__(self) -> None:
        if self.guard is not None and self.guard not in GUARDS:
            raise ValueError(f"State.guard: {self.guard!r}; allowed: None, {', '.join(GUARDS)}")


@dc.dataclass(frozen=True)
class Switch:
    """A flag, 0 before ``at`` and 1 from it on, raised by a timed event at exactly ``at`` (the
    integrator stops there; outputs never depend on time). The equation sees x = [flag]."""

    port: str  # the flag's output port
    at: float  # the time it rises (> 0)

    @property
    def hold_period(self) -> float:
        """The period of the event (or hold) raising the flag at ``at``: far beyond any run,
        so that it fires once, at the onset."""
        return 1e9 * max(self.at, 1.0)


@dc.dataclass(frozen=True)
class Block:
    """One block: its ports, its state and its equation (see the module docstring)."""

    name: str
    inputs: dict[str, int]  # input port name -> size, in port order
    outputs: dict[str, int]  # computed output port name -> size; the state's port comes after
    equation: Callable
    state: State | Switch | None = None
    time: bool = False  # the equation reads t
    # The output ports (or the state's port) the log records under their own names, beside
    # the log's standard signals (simulate.py); a standard signal's port need not be named.
    logged: tuple[str, ...] = ()
    # The output ports that act on the plant as generalized forces (n each, summed into its
    # applied generalized force input): joint friction, an external disturbance.
    forces: tuple[str, ...] = ()
    # Standard log signals this block gives in place of the signal of that name (log name ->
    # its output port): the true x and e of ``task_error`` when the controller's are measured.
    log_as: dict[str, str] = dc.field(default_factory=dict)
    # The block reads the plant's true state on its ``state`` input, never the measured one
    # (``sensing:``): a monitor, the log's true error, an effect acting on the arm itself.
    true_state: bool = False
    # On the fused backends, left out of the fused controller as a symbolic block of its own:
    # a device effect between the plant and the controller (a block with ``forces``, and a
    # user's extra block, always are).
    apart: bool = False


@dc.dataclass(frozen=True)
class Setup:
    """What a block's ``declare(setup)`` takes from the scenario: the whole scenario (its
    config sections; ``gains``: the law's gains config) and the arm it runs on."""

    scenario: Scenario
    robot: RobotModel | None = None

    @property
    def gains(self) -> Any:
        """The law's gains config (``scenario.controller.gains``)."""
        return self.scenario.controller.gains

    @property
    def period(self) -> float | None:
        """The controller's sample period: None in the continuous time model."""
        return sample_period(self.scenario.time_model)

    @classmethod
    def of(cls, robot: RobotModel | None = None, **sections: Any) -> Setup:
        """A setup from the default scenario with the ``sections`` given (``controller=``,
        ``actuator=``...), for declaring a block alone.

        Args:
            robot: the arm (blocks that read its model need it).
            **sections: fields of :class:`~satfault_drake.scenario.Scenario` to replace.

        Returns:
            The setup.
        """
        return cls(dc.replace(Scenario(), **sections), robot)


def sample_period(time_model: TimeModelConfig) -> float | None:
    """The estimators' sample period: None in the continuous time model."""
    return time_model.period if time_model.kind == "sampled" else None


class BlockSystem(LeafSystem):
    """A :class:`Block` as a Python LeafSystem: each evaluation calls its equation on numbers.

    Outputs depend only on the inputs, the time and the state the block reads; several outputs
    are computed together, once per context, through a cache entry.
    """

    def __init__(self, block: Block) -> None:
        super().__init__()
        self.block = block
        self.set_name(block.name)
        self.inputs = {k: self.DeclareVectorInputPort(k, n) for k, n in block.inputs.items()}
        tickets = {self.input_port_ticket(p.get_index()) for p in self.inputs.values()}
        if block.time:
            tickets.add(self.time_ticket())
        state, self._read = block.state, lambda context: None
        if isinstance(state, Switch):
            index = self.DeclareDiscreteState(1)
            # A periodic event whose period is far beyond any run fires once, at the onset.
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=state.hold_period, offset_sec=state.at, update=self._raise
            )
        elif state is not None and state.period is None:
            index = self.DeclareContinuousState(BasicVector(np.asarray(state.initial, float)))
            tickets.add(self.xc_ticket())
            self._read = lambda c: c.get_continuous_state_vector().CopyToVector()
        elif state is not None:
            index = self.DeclareDiscreteState(np.asarray(state.initial, dtype=float))
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=state.period, offset_sec=0.0, update=self._update
            )
        if isinstance(state, Switch) or (state is not None and state.period is not None):
            tickets.add(self.discrete_state_ticket(index))
            self._read = lambda c: c.get_discrete_state(index).CopyToVector()

        if not tickets:  # a constant block: its outputs depend on nothing
            tickets.add(self.nothing_ticket())

        def outputs(context: Context) -> dict:
            return self._evaluate(context)[0]

        calc = outputs
        if len(block.outputs) > 1:
            entry = self.DeclareCacheEntry(
                description=f"{block.name} outputs",
                value_producer=ValueProducer(
                    allocate=lambda: AbstractValue.Make(object()),
                    calc=lambda c, value: value.set_value(outputs(c)),
                ),
                prerequisites_of_calc=tickets,
            )
            calc, tickets = entry.Eval, {entry.ticket()}
        self.outputs = {
            k: self.DeclareVectorOutputPort(
                k, n, lambda c, out, k=k: out.SetFromVector(calc(c)[k]), tickets
            )
            for k, n in block.outputs.items()
        }
        if state is not None:
            self.outputs[state.port] = self.DeclareStateOutputPort(state.port, index)

    def _evaluate(self, context: Context) -> tuple[dict, np.ndarray | None]:
        u = {k: port.Eval(context) for k, port in self.inputs.items()}
        t = context.get_time() if self.block.time else None
        return self.block.equation(NUMERIC, u, self._read(context), t)

    def _update(self, context: Context, xd: DiscreteValues) -> EventStatus:
        state = self.block.state
        rate = self._evaluate(context)[1]
        x = rate if state.difference else self._read(context) + state.period * rate
        xd.set_value(state.post_update(NUMERIC, x) if state.post_update else x)
        return EventStatus.Succeeded()

    def _raise(self, context: Context, xd: DiscreteValues) -> EventStatus:
        xd.get_mutable_vector(0).SetAtIndex(0, 1.0)
        return EventStatus.Succeeded()


class ContinuousBlockSystem(BlockSystem):
    """A :class:`BlockSystem` with continuous state, ẋ = the equation's rate (only such a
    block overrides the derivatives, which Drake would otherwise call on every block)."""

    def DoCalcTimeDerivatives(self, context: Context, derivatives) -> None:  # noqa: ANN001
        derivatives.get_mutable_vector().SetFromVector(self._evaluate(context)[1])


def python_system(block: Block) -> BlockSystem:
    """The block as a Python LeafSystem."""
    continuous = isinstance(block.state, State) and block.state.period is None
    return (ContinuousBlockSystem if continuous else BlockSystem)(block)
