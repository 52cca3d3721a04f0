"""A declared block as Drake C++ systems: its equation's expressions in ``SymbolicVectorSystem`` s.

:func:`symbolic_system` calls a :class:`~satfault_drake.systems.block.Block`'s equation on
symbolic variables (one vector per input port) and makes of the expressions a
``SymbolicVectorSystem`` that Drake evaluates in C++, with no Python call per evaluation, in a
small Diagram with the same named ports as the block's Python form, so both are wired by the
same code. Values the equation shares (:class:`~satfault_drake.ops.StagedOps`) are evaluated
once, in stages, each by its own system, in a chain: each stage's system is fed by the one
before it, and passes on, with its own values, only the variables a later one reads (a
symbolic system costs about as much per variable it is fed as per node it evaluates; a
7-joint arm's regressor is a dozen stages of a few hundred values). Every system of a block
(each stage's and the last one's, with the Multiplexer in front of the first and a
Demultiplexer behind the last) sits in the block's one Diagram, not in a Diagram of its own:
each level of nesting is more ports whose caches Drake invalidates at every change of state
and time, and one level fewer made an evaluation of the fig3 diagram about 11 % cheaper, its
runs 9–18 % faster, the values the same bit for bit (README, Performance).

A state starts at x(0) = x0 without any context set-up: the system's state is z = x − x0,
whose default is 0, and the equation sees x = z + x0. A sampled state or a timed switch is held
by a ZeroOrderHold (Drake 1.51's SymbolicVectorSystem cannot be discrete inside a diagram with
continuous state): a symbolic system computes the next z from z and the inputs, the hold
samples it at each update time and keeps it until the next, which is the update the Python
block makes with a periodic discrete event.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Demultiplexer,
    Multiplexer,
    ZeroOrderHold,
)

from satfault_drake.ops import StagedOps, expressions
from satfault_drake.systems.block import Block, Switch
from satfault_drake.systems.plan import emit_chain, memory, next_sample, stage_plan, switch_hold


class Inputs:
    """The named input ports of a symbolic block, each a vector of symbolic variables."""

    def __init__(self) -> None:
        self.ports: list[tuple[str, np.ndarray]] = []

    def add(self, name: str, size: int) -> np.ndarray:
        """Declares an input port; returns its variables (use them as expressions)."""
        variables = sym.MakeVectorVariable(size, name)
        self.ports.append((name, variables))
        return variables


def symbolic_system(block: Block, continuous: bool = True) -> Diagram:
    """The block as C++ systems with the block's named ports (see the module docstring);
    ``continuous``: whether the diagram it goes into has continuous state."""
    with np.errstate(all="ignore"):  # Drake's symbolic arithmetic raises numpy's "invalid" flag
        return _symbolic_system_of(block, continuous)


def _symbolic_system_of(block: Block, continuous: bool) -> Diagram:
    name, state = block.name, block.state
    ops = StagedOps(name)
    inputs = Inputs()
    u = {k: expressions(inputs.add(k, size)) for k, size in block.inputs.items()}
    t = sym.Variable("t")
    now, time = (sym.Expression(t), t) if block.time else (None, None)
    stages = ops.stages
    if state is None:
        outs, _ = block.equation(ops, u, None, now)
        return make_block(
            name, inputs, _ordered(block, outs), time=time, stages=stages, constant=continuous
        )
    switch = isinstance(state, Switch)
    x0 = np.zeros(1) if switch else np.asarray(state.initial, dtype=float)
    if not switch and state.period is None:
        z, x = memory(name, x0)
        outs, rate = block.equation(ops, u, x, now)
        outputs = [*_ordered(block, outs), (state.port, x)]
        return make_block(name, inputs, outputs, state=z, dynamics=rate, time=time, stages=stages)
    held = Inputs()
    z, x = memory(f"{name}_held", x0)
    held.ports.append((f"{name}_held", z))
    outs, rate = block.equation(ops, u, x, now)
    if switch:  # the flag's next value is [t >= at]; its hold samples it once, at `at`
        next_inputs, z_next = held, [sym.if_then_else(t >= state.at, 1.0, x[0])]
        hold = switch_hold(state)
    else:
        next_inputs = Inputs()
        next_inputs.ports = held.ports + inputs.ports
        z_next = next_sample(ops, state, x, rate, x0)
        hold = ZeroOrderHold(state.period, x0.size, offset_sec=0.0)
    builder = DiagramBuilder()
    update_targets, update_outs = _add_block(
        builder,
        f"{name}_update",
        next_inputs,
        [("next", np.asarray(z_next))],
        time=t if switch else time,
        stages=None if switch else stages,
        constant=continuous,
    )
    out_inputs = Inputs()
    out_inputs.ports = held.ports + (inputs.ports if outs else [])
    outputs = [*_ordered(block, outs), (state.port, x)]
    readout_targets, readout_outs = _add_block(
        builder,
        f"{name}_state",
        out_inputs,
        outputs,
        time=time,
        stages=stages if outs else None,
        constant=continuous,
    )
    builder.AddSystem(hold)
    hold.set_name(f"{name}_hold")
    builder.Connect(update_outs["next"], hold.get_input_port())
    held_name = f"{name}_held"
    for port in update_targets.pop(held_name) + readout_targets.pop(held_name):
        builder.Connect(hold.get_output_port(), port)
    targets = {
        port_name: update_targets.get(port_name, []) + readout_targets.get(port_name, [])
        for port_name, _ in inputs.ports
    }
    _export(builder, targets, readout_outs)
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def _ordered(block: Block, outs: dict) -> list[tuple[str, np.ndarray]]:
    return [(k, np.asarray(outs[k], dtype=object).ravel()) for k in block.outputs]


def make_block(
    name: str, inputs: Inputs, outputs: list[tuple[str, np.ndarray]], **options: Any
) -> Diagram:
    """A Diagram with the block's named ports around its SymbolicVectorSystem(s), all in it
    (``options``: those of :func:`_add_block`)."""
    builder = DiagramBuilder()
    _export(builder, *_add_block(builder, name, inputs, outputs, **options))
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def _add_block(
    builder: DiagramBuilder,
    name: str,
    inputs: Inputs,
    outputs: list[tuple[str, np.ndarray]],
    *,
    state: np.ndarray | None = None,
    dynamics: np.ndarray | None = None,
    time: sym.Variable | None = None,
    stages: list[tuple[np.ndarray, np.ndarray]] | None = None,
    constant: bool = True,
) -> tuple[dict[str, list], dict]:
    """The block's SymbolicVectorSystem(s) added to ``builder``; returns, by port name, the
    input ports each of its inputs feeds and its output ports.

    ``state`` are the variables z with ż = dynamics; ``outputs`` are (port name,
    expressions) in port order. ``stages`` (from :class:`StagedOps`) are computed first, in
    order, each by its own system (:func:`~satfault_drake.systems.plan.stage_plan`, emitted
    by :func:`~satfault_drake.systems.plan.emit_chain`), the first fed by the block's inputs.
    A system without state gets a constant one when ``constant`` (a diagram with continuous
    state).
    """
    finals = [e for _, e in outputs for e in np.asarray(e, dtype=object).ravel()]
    first, last = emit_chain(
        builder,
        stage_plan(stages or [], finals),
        [v for _, variables in inputs.ports for v in variables],
        lambda k: f"{name}_math" if k is None else f"{name}_stage{k}",
        time=time,
        constant=constant,
        state=state,
        dynamics=dynamics,
    )
    exported: dict[str, list] = {port_name: [] for port_name, _ in inputs.ports}
    sizes = [len(v) for _, v in inputs.ports]
    if len(sizes) == 1:
        exported[inputs.ports[0][0]].append(first.get_input_port())
    elif len(sizes) > 1:
        mux = builder.AddSystem(Multiplexer(input_sizes=sizes))
        mux.set_name(f"{first.get_name()}_inputs")
        builder.Connect(mux.get_output_port(0), first.get_input_port())
        for k, (port_name, _) in enumerate(inputs.ports):
            exported[port_name].append(mux.get_input_port(k))
    out_sizes = [np.asarray(e, dtype=object).size for _, e in outputs]
    if len(out_sizes) == 1:
        return exported, {outputs[0][0]: last.get_output_port()}
    demux = builder.AddSystem(Demultiplexer(output_ports_sizes=out_sizes))
    demux.set_name(f"{last.get_name()}_outputs")
    builder.Connect(last.get_output_port(), demux.get_input_port(0))
    return exported, {
        port_name: demux.get_output_port(k) for k, (port_name, _) in enumerate(outputs)
    }


def _export(builder: DiagramBuilder, targets: dict[str, list], outputs: dict) -> None:
    """Each input by its name (one exported port feeding all its targets), each output."""
    for port_name, ports in targets.items():
        builder.ExportInput(ports[0], port_name)
        for port in ports[1:]:
            builder.ConnectInput(port_name, port)
    for port_name, port in outputs.items():
        builder.ExportOutput(port, port_name)
