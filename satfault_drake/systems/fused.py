"""The controller's blocks fused into as few C++ systems as their shared values need
(``backend: fused``).

:func:`fused_system` calls the same block declarations as the other backends
(:class:`~satfault_drake.systems.block.Block`), each on the expressions of the blocks feeding
it, so that the whole controller (the plant's state in, the actuation out, with the monitor) is
one set of expressions, generated, never written by hand. Every block output and every value a
block shares (:class:`FusedOps`) is a stage: new variables standing for its expressions, so no
value is evaluated twice; a stage read at one place, or cheap enough to repeat
(:data:`~satfault_drake.systems.plan.INLINE_COST`), is written into its reader instead. The
stages are grouped by depth (a stage is one level above the deepest stage it reads; the
planner and the emitters are :mod:`satfault_drake.systems.plan`'s), and each level is one
``SymbolicVectorSystem`` fed by the one before it (the values later levels read are passed
along); one last system computes what the loop needs:

    [state, memory, flags] ─▶ hot1 ─▶ … ─▶ hotk ─▶ hot ─┬▶ actuation (tau_applied) ─▶ plant
             │                                           └▶ ż of every estimator ─▶ Integrator
             └▶ fused_inputs (logged)                       (sampled: their next samples ─▶
                                                              ZeroOrderHold)

The memory is one C++ ``Integrator`` of all the estimators' states (z = x − x0, as in
:mod:`satfault_drake.systems.symbolic`), or in the sampled time model one ZeroOrderHold of
their next values (the composed diagram's holds, stacked). Nothing else is evaluated in the
loop: the log samples the controller's inputs (``fused_inputs``: the plant's state, the
memory, the switches' flags), and every other signal, a function of them, is computed from
those samples after the run by the :class:`Readout`, a Diagram of its own on the same
expressions. Drake 1.51 asks every SymbolicVectorSystem of a diagram with continuous state for
its derivatives, and a stateless one carries a constant state whose (zero) derivative copies
its whole environment at every evaluation: a readout in the loop cost that for every signal.
The ports the loop and the run guard read (the actuation, the estimators' states) are named as
the blocks' ports, so the diagram wires the fused controller as it wires the blocks. Its
systems are added to the closed loop's own builder, not to a Diagram of their own
(:class:`FusedPorts` names their ports): a nested Diagram's exported ports and derivatives
cost about 6 % of an evaluation of the compiled loop.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable
from typing import Any

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    Integrator,
    Multiplexer,
    PassThrough,
    ZeroOrderHold,
)

import satfault_drake.systems.compiled as compiled
from satfault_drake.ops import StagedOps, as_expression, expressions
from satfault_drake.systems.block import Block, State, Switch
from satfault_drake.systems.plan import (
    emit_chain,
    memory,
    next_sample,
    shared_plan,
    switch_hold,
)

NAME = "fused_controller"
INPUTS = "fused_inputs"  # the output port the log samples (the controller's inputs)
_SIMPLE = (sym.ExpressionKind.Var, sym.ExpressionKind.Constant)


@dc.dataclass
class _Memory:
    """The states the fused controller keeps: a state block's x, or a switch's flag."""

    block: Block
    variables: np.ndarray  # z (continuous state) or the held values
    x0: np.ndarray


def fused_system(
    blocks: list[Block],
    sources: dict[str, str],
    period: float | None = None,
    continuous: bool = True,
    signals: tuple[str, ...] | None = None,
    compiled: bool = False,
    *,
    builder: DiagramBuilder,
    log_sources: dict[str, str] | None = None,
) -> FusedController:
    """The blocks as one fused controller (see the module docstring), its systems added to
    ``builder``, the closed loop's.

    ``blocks`` are the declared blocks to fuse (any order), ``sources`` the law's
    "block.port" sources of the signals that are not one output port of their name
    (:attr:`satfault_drake.laws.Law.sources`), ``period`` the sampled time model's period (None:
    continuous), ``continuous`` whether the diagram it goes into has continuous state (a
    continuous plant; without it the systems need no constant state). Inputs the blocks do not
    produce (the plant's ``state``) are the system's input ports; its outputs are what the
    loop and the run guard read (the actuation, the estimators' states) and ``fused_inputs``,
    for the log; the readout gives the other signals from that (those named in ``signals``,
    default all). With ``compiled`` the loop's system (``hot``) is one compiled function
    (:mod:`satfault_drake.systems.compiled`), and so is each readout. ``log_sources``: the
    "block.port" the readout gives a signal from in place of the one of its name (the true x
    and e of ``task_error`` when the controller's are measured).
    """
    with np.errstate(all="ignore"):  # Drake's symbolic arithmetic raises numpy's "invalid" flag
        fusion = _Fusion(blocks, sources, period, continuous or period is None)
        fusion.log_sources = dict(log_sources or {})
        fusion.wanted = signals
        fusion.compiled = compiled
        return fusion.build(builder)


class Readout:
    """Every signal the fused blocks export, computed from the controller's inputs (the
    ``fused_inputs`` port: the plant's state, the memory, the flags) at one time, in a Diagram
    of its own; the same expressions as the controller's, so the same values."""

    def __init__(
        self, diagram: Diagram, signals: list[tuple[str, int]], inputs: list[tuple[str, int]]
    ) -> None:
        self.diagram: Diagram | None = diagram  # (None: compiled, CompiledReadout)
        self.signals = signals  # (port name, size), in output order
        self.inputs = inputs  # the layout of fused_inputs: (name, size), in order
        self._context = diagram.CreateDefaultContext()
        self._input = diagram.get_input_port(0)
        self._output = diagram.get_output_port(0)

    def at(self, t: float, inputs: np.ndarray) -> dict[str, np.ndarray]:
        """The signals at time ``t`` from the ``fused_inputs`` vector ``inputs``."""
        self._context.SetTime(t)
        self._input.FixValue(self._context, np.asarray(inputs, dtype=float))
        return self._split(np.array(self._output.Eval(self._context)))

    def over(self, t: np.ndarray, inputs: np.ndarray) -> dict[str, np.ndarray]:
        """The signals at each sample: ``t`` (k,) and ``inputs`` (k, m); each (k, size)."""
        rows = np.empty((len(t), sum(size for _, size in self.signals)))
        for i, (ti, ui) in enumerate(zip(t, inputs, strict=True)):
            self._context.SetTime(float(ti))
            self._input.FixValue(self._context, ui)
            rows[i] = self._output.Eval(self._context)
        return self._split(rows, axis=1)

    def input_of(self, name: str, inputs: np.ndarray) -> np.ndarray:
        """The entries of one input (``state``...) in ``fused_inputs`` samples (k, m)."""
        k = 0
        for key, size in self.inputs:
            if key == name:
                return inputs[:, k : k + size]
            k += size
        raise KeyError(name)

    def _split(self, values: np.ndarray, axis: int = 0) -> dict[str, np.ndarray]:
        out, k = {}, 0
        for name, size in self.signals:
            out[name] = values[k : k + size] if axis == 0 else values[:, k : k + size]
            k += size
        return out


class CompiledReadout(Readout):
    """The readout as a compiled function (``backend: compiled``,
    :func:`satfault_drake.systems.compiled.batch`): the signals at every sample in one call,
    or at one sample (the run guard's J) through the loop's kind of call
    (:func:`satfault_drake.systems.compiled.kernel`)."""

    def __init__(self, signals: list[tuple[str, int]], inputs: list[tuple[str, int]]) -> None:
        # (attach gives the functions when the library, the loop's and the readouts', is
        # compiled)
        self._batch: Callable = compiled.unset_function
        self._one: Callable = compiled.unset_function
        self.diagram = None
        self.signals = signals
        self.inputs = inputs
        self._width = sum(size for _, size in signals)
        self._row = np.empty(self._width)

    def attach(self, library: compiled.Library, name: str, constants: np.ndarray) -> None:
        """Takes the readout's functions ``name`` (one sample) and ``name``_batch, reading
        ``constants`` (their source's)."""
        m = sum(size for _, size in self.inputs)
        self._batch = compiled.batch(library, name)
        self._one = compiled.kernel(library, name, m, self._width, constants)
        self._constants = np.array(constants, dtype=float)
        if self._constants.size != compiled.constants_count(library, name):
            raise ValueError(f"{name}: constants of another source")

    def at(self, t: float, inputs: np.ndarray) -> dict[str, np.ndarray]:
        self._one(np.ascontiguousarray(inputs, dtype=float), t, self._row)
        return self._split(self._row.copy())

    def over(self, t: np.ndarray, inputs: np.ndarray) -> dict[str, np.ndarray]:
        t = np.ascontiguousarray(t, dtype=float)
        u = np.ascontiguousarray(inputs, dtype=float)
        rows = np.empty((t.size, self._width))
        m = u.shape[1] if u.ndim == 2 else 0
        c = self._constants.ctypes.data
        self._batch(c, u.ctypes.data, t.ctypes.data, t.size, m, self._width, rows.ctypes.data)
        return self._split(rows, axis=1)


class FusedPorts:
    """The fused controller's ports by name, as a system's: its systems are the closed loop's
    own (the module docstring says why), so this stands for them where the diagram wires
    blocks by their port names and the run guard reads a block's state port."""

    def __init__(
        self, inputs: dict[str, InputPort], outputs: dict[str, OutputPort], systems: list
    ) -> None:
        self.inputs = inputs  # the external inputs' ports (the plant's state), by name
        self._outputs = outputs
        self._systems = systems

    def get_name(self) -> str:
        return NAME

    def HasOutputPort(self, name: str) -> bool:
        return name in self._outputs

    def GetOutputPort(self, name: str) -> OutputPort:
        return self._outputs[name]

    def GetSystems(self) -> list:
        return list(self._systems)

    def owns(self, port: OutputPort) -> bool:
        """Whether ``port`` belongs to one of the controller's systems."""
        return any(port.get_system() is system for system in self._systems)


@dc.dataclass
class FusedController:
    """The fused controller: its ports in the diagram, the readout of its signals, and one of
    J alone (the run guard's, once per log period)."""

    ports: FusedPorts
    readout: Readout
    jacobian: Readout | None
    # compiled, continuous: the one system computed in Python at every derivative evaluation
    # (the run guard counts evaluations there instead of running a monitor after every step)
    loop: compiled.CompiledSystem | None = None


@dc.dataclass
class _Unit:
    """Compiled functions built into one library: their C, the entry points called from
    Python, and what gives each system or readout its function once it is compiled."""

    optimized: bool  # the loop's (CFLAGS), or compiled fast (READOUT_CFLAGS)
    sources: list[str] = dc.field(default_factory=list)
    entry_points: list[tuple[str, int, int]] = dc.field(default_factory=list)
    attach: list[Callable[[compiled.Library], None]] = dc.field(default_factory=list)

    def compile(self) -> None:
        if not self.sources:
            return
        flags = compiled.CFLAGS if self.optimized else compiled.READOUT_CFLAGS
        library = compiled.compile_library("\n".join(self.sources), self.entry_points, flags)
        for attach in self.attach:
            attach(library)


class _Recorder:
    """A builder's AddSystem and Connect, keeping the systems added."""

    def __init__(self, builder: DiagramBuilder) -> None:
        self._builder = builder
        self.systems: list = []

    def AddSystem(self, system: Any) -> Any:
        self.systems.append(system)
        return self._builder.AddSystem(system)

    def Connect(self, source: OutputPort, sink: InputPort) -> None:
        self._builder.Connect(source, sink)


class FusedOps(StagedOps):
    """StagedOps that also make a shared value of each exp() and norm (one for identical calls
    in any of the fused blocks: the gates of (19) and (20) are the same exp(-K‖ξ‖)) and of the
    rate a projection reads three times. The same arithmetic, each value evaluated once."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self._calls: dict[str, sym.Expression] = {}

    def _once(self, key: str, make: Callable[[], sym.Expression]) -> sym.Expression:
        if key not in self._calls:
            self._calls[key] = self.share(np.array([make()]))[0]
        return self._calls[key]

    def exp(self, x: sym.Expression) -> sym.Expression:  # type: ignore[override]
        return self._once(f"exp {x}", lambda: sym.exp(x))

    def norm(self, x: np.ndarray) -> sym.Expression:  # type: ignore[override]
        return self._once(f"norm {list(map(str, x))}", lambda: StagedOps.norm(x))

    def project(  # type: ignore[override]
        self, x: np.ndarray, rate: np.ndarray, lo: float, hi: float
    ) -> np.ndarray:
        return StagedOps.project(x, self.share(np.asarray(rate)), lo, hi)


class _Fusion:
    def __init__(
        self, blocks: list[Block], sources: dict[str, str], period: float | None, continuous: bool
    ):
        self.blocks, self.sources, self.period = list(blocks), dict(sources), period
        self.continuous = continuous
        self.wanted: tuple[str, ...] | None = None  # the signals the readout computes
        self.log_sources: dict[str, str] = {}  # signal -> "block.port" the readout gives
        self.compiled = False  # the loop as one compiled function (systems/compiled.py)
        # compiled: the loop's function and the readouts', each a library of its own (the
        # loop optimized, the readouts, evaluated once per logged sample, compiled fast)
        self.units = {"loop": _Unit(True), "readouts": _Unit(False)}
        self.loop: compiled.CompiledSystem | None = None  # compiled: the loop's system
        self.ops = FusedOps(NAME)
        self.t = sym.Variable("t")
        self.inputs: dict[str, np.ndarray] = {}  # external input port -> its variables
        self.signals: dict[tuple[str, str], np.ndarray] = {}  # (block, port) -> expressions
        self.memory: list[_Memory] = []
        self.flags: list[_Memory] = []
        self.rates: dict[str, np.ndarray] = {}  # block -> ẋ (or its Euler rate)
        # each stage's variables read (by its variable's id), shared by the plans of the loop
        # and the readouts (shared_plan)
        self.variables_of: dict[int, set[int]] = {}
        produced = {k for b in blocks for k in b.outputs}
        produced |= {b.state.port for b in blocks if b.state is not None}
        self.external = {k for b in blocks for k in b.inputs} - produced - set(sources)

    # ---- composition -------------------------------------------------------------------

    def _find(self, name: str) -> np.ndarray | None:
        if name in self.sources:
            return self.signals.get(tuple(self.sources[name].split(".")))
        if name in self.external:
            return self.inputs[name]
        found = [v for (_, port), v in self.signals.items() if port == name]
        return found[0] if found else None

    def _compose(self) -> None:
        for block in self.blocks:  # memory first: a state's value needs no other block
            state = block.state
            if state is None:
                continue
            if isinstance(state, Switch):
                z = sym.MakeVectorVariable(1, f"{block.name}_flag")
                self.flags.append(_Memory(block, z, np.zeros(1)))
                x = expressions(z)
            else:
                x0 = np.asarray(state.initial, dtype=float)
                z, x = memory(block.name, x0)
                self.memory.append(_Memory(block, z, x0))
            self.signals[block.name, state.port] = x
        for name in sorted(self.external):
            size = next(b.inputs[name] for b in self.blocks if name in b.inputs)
            self.inputs[name] = expressions(sym.MakeVectorVariable(size, name))
        pending = list(self.blocks)
        while pending:
            ready = [b for b in pending if all(self._find(k) is not None for k in b.inputs)]
            if not ready:
                names = ", ".join(b.name for b in pending)
                raise ValueError(f"fused: the inputs of {names} form a loop or have no source")
            block = ready[0]
            pending.remove(block)
            u = {k: self._find(k) for k in block.inputs}
            x = self.signals.get((block.name, block.state.port)) if block.state else None
            outs, rate = block.equation(self.ops, u, x, sym.Expression(self.t))
            for port in block.outputs:
                value = np.array([as_expression(e) for e in np.asarray(outs[port]).ravel()])
                simple = all(e.get_kind() in _SIMPLE for e in value)
                self.signals[block.name, port] = value if simple else self.ops.share(value)
            if isinstance(block.state, State):
                self.rates[block.name] = np.asarray(rate, dtype=object).ravel()

    # ---- build -------------------------------------------------------------------------

    def build(self, parent: DiagramBuilder) -> FusedController:
        self._compose()
        sampled = self.period is not None
        memory_vars = [v for m in self.memory for v in m.variables]
        flag_vars = [v for m in self.flags for v in m.variables]
        outputs = self._outputs()
        rate = (
            np.concatenate([self.rates[m.block.name] for m in self.memory])
            if self.memory
            else np.zeros(0, dtype=object)
        )
        nxt = []
        if sampled:  # the next samples: x + T ẋ (projected), and the command to hold
            for m in self.memory:
                x = expressions(m.variables) + m.x0
                nxt.append(next_sample(self.ops, m.block.state, x, self.rates[m.block.name], m.x0))

        builder: Any = _Recorder(parent)
        first = [v for name in sorted(self.inputs) for v in _vars(self.inputs[name])]
        first += memory_vars + flag_vars
        sizes = [self.inputs[name].size for name in sorted(self.inputs)]
        if memory_vars:
            sizes.append(len(memory_vars))
        if flag_vars:
            sizes.append(len(flag_vars))
        mux = builder.AddSystem(Multiplexer(input_sizes=sizes))
        mux.set_name(f"{NAME}_inputs")
        # What the log samples is the controller's inputs (plant state, memory, flags): every
        # other signal is a function of them, computed after the run by the readout.
        exported = {INPUTS: mux.get_output_port(0)}
        m = len(memory_vars)
        if sampled:  # the next samples, and the command the diagram's hold samples (or,
            # with the actuator fused, the actuation a discrete plant holds over its step)
            command = "tau_applied" if "tau_applied" in dict(outputs) else "tau_cmd"
            finals = list(np.concatenate(nxt + [self._find(command)])) if m else []
            names = ["memory_next", command]
        else:  # the memory's rate and the actuation
            finals = [*rate, *self._find("tau_applied")]
            names = ["memory_rate", "tau_applied"]
        finals = [as_expression(e) for e in finals]
        memory_port = None
        if finals:
            port = self._chain(
                builder, "hot", finals, mux.get_output_port(0), first, self.continuous
            )
            split = builder.AddSystem(Demultiplexer([m, len(finals) - m]))
            split.set_name(f"{NAME}_hot_split")
            builder.Connect(port, split.get_input_port(0))
            exported[names[1]] = split.get_output_port(1)
            if m and sampled:  # the estimators' next values, held until the next sample
                memory = builder.AddSystem(ZeroOrderHold(self.period, m, offset_sec=0.0))
            elif m:  # z' = rate
                memory = builder.AddSystem(Integrator(m))
            if m:
                memory.set_name(f"{NAME}_memory")
                builder.Connect(split.get_output_port(0), memory.get_input_port())
                memory_port = memory.get_output_port()
        if memory_port is not None:  # the state ports from the memory itself (the run guard
            # reads them)
            sizes = [m.x0.size for m in self.memory]
            x0_all = np.concatenate([m.x0 for m in self.memory])
            x0 = builder.AddSystem(ConstantVectorSource(x0_all))
            x0.set_name(f"{NAME}_x0")
            add = builder.AddSystem(Adder(2, sum(sizes)))  # x = z + x0
            add.set_name(f"{NAME}_x")
            builder.Connect(memory_port, add.get_input_port(0))
            builder.Connect(x0.get_output_port(), add.get_input_port(1))
            states = builder.AddSystem(Demultiplexer(sizes))
            states.set_name(f"{NAME}_states")
            builder.Connect(add.get_output_port(), states.get_input_port(0))
            for k, m in enumerate(self.memory):
                exported[m.block.state.port] = states.get_output_port(k)
        port = len(self.inputs)
        if memory_port is not None:
            builder.Connect(memory_port, mux.get_input_port(port))
            port += 1
        if flag_vars:
            flags = []
            for m in self.flags:
                one = builder.AddSystem(ConstantVectorSource(np.ones(1)))
                one.set_name(f"{m.block.name}_on")
                flag = builder.AddSystem(switch_hold(m.block.state))
                flag.set_name(f"{m.block.name}_switch")
                builder.Connect(one.get_output_port(), flag.get_input_port())
                flags.append(flag.get_output_port())
            if len(flags) == 1:
                builder.Connect(flags[0], mux.get_input_port(port))
            else:
                fmux = builder.AddSystem(Multiplexer(input_sizes=[1] * len(flags)))
                for k, f in enumerate(flags):
                    builder.Connect(f, fmux.get_input_port(k))
                builder.Connect(fmux.get_output_port(0), mux.get_input_port(port))
        inputs = {name: mux.get_input_port(k) for k, name in enumerate(sorted(self.inputs))}
        ports = FusedPorts(inputs, exported, builder.systems)
        wanted = [(k, e) for k, e in outputs if self.wanted is None or k in self.wanted]
        J = [(k, e) for k, e in outputs if k == "J"]
        readout = self._readout(wanted, first)
        jacobian = self._readout(J, first) if J else None
        for unit in self.units.values():
            unit.compile()
        loop = self.loop if not sampled else None  # (sampled: evaluated once per sample)
        return FusedController(ports, readout, jacobian, loop)

    def _readout(self, outputs: list[tuple[str, np.ndarray]], first: list) -> Readout:
        """Every signal from the controller's inputs, as a Diagram of its own (never
        integrated, so its systems are stateless), or compiled with the loop."""
        layout = [(name, self.inputs[name].size) for name in sorted(self.inputs)]
        layout += [("memory", sum(m.x0.size for m in self.memory))]
        layout += [("flags", len(self.flags))]
        signals = [(name, e.size) for name, e in outputs]
        if self.compiled:  # the same planned values, one compiled call for every sample
            values = [as_expression(e) for e in np.concatenate([e for _, e in outputs])]
            plan = shared_plan(self.ops.stages, values, first, self.variables_of)
            levels, finals = plan.levels, plan.finals
            unit = self.units["readouts"]
            name = f"readout{len(unit.sources) + 1}"
            code = compiled.c_source(first, self.t, levels, finals, name)
            unit.sources.append(code)
            readout = CompiledReadout(signals, layout)
            unit.entry_points.append((name, len(first), sum(size for _, size in signals)))
            unit.attach.append(lambda lib: readout.attach(lib, name, code.constants))
            return readout
        builder = DiagramBuilder()
        entry = builder.AddSystem(PassThrough(len(first)))
        entry.set_name(f"{NAME}_readout_inputs")
        values = np.concatenate([e for _, e in outputs])
        values = [as_expression(e) for e in values]
        port = self._chain(builder, "readout", values, entry.get_output_port(), first, False)
        builder.ExportInput(entry.get_input_port(), INPUTS)
        builder.ExportOutput(port, "signals")
        diagram = builder.Build()
        diagram.set_name(f"{NAME}_readout")
        return Readout(diagram, signals, layout)

    def _chain(
        self,
        builder: DiagramBuilder,
        name: str,
        finals: list[sym.Expression],
        source: OutputPort,
        carried: list[sym.Variable],
        constant: bool,
    ) -> OutputPort:
        """Systems computing the ``finals`` from ``source`` (whose values are the variables
        ``carried``), planned by :func:`~satfault_drake.systems.plan.shared_plan`: a level of
        shared values per depth, each passing on what the levels above it read, then one
        system for the finals (:func:`~satfault_drake.systems.plan.emit_chain`), or the
        compiled loop; returns the finals' port."""
        plan = shared_plan(self.ops.stages, finals, carried, self.variables_of)
        if self.compiled and name == "hot":  # the loop as one compiled function
            return self._compiled(builder, name, plan.levels, plan.finals, source, carried)
        first, last = emit_chain(
            builder,
            plan,
            carried,
            lambda d: f"{NAME}_{name}" if d is None else f"{NAME}_{name}{d + 1}",
            time=self.t,
            constant=constant,
        )
        builder.Connect(source, first.get_input_port())
        return last.get_output_port()

    def _compiled(
        self,
        builder: DiagramBuilder,
        name: str,
        levels: list[list[tuple[sym.Variable, sym.Expression]]],
        finals: list[sym.Expression],
        source: OutputPort,
        carried: list[sym.Variable],
    ) -> OutputPort:
        """The planned values as one compiled function in one system (systems/compiled.py)."""
        unit = self.units["loop"]
        code = compiled.c_source(carried, self.t, levels, finals, name)
        unit.sources.append(code)
        unit.entry_points.append((name, len(carried), len(finals)))
        timed = any(
            v.get_id() == self.t.get_id()
            for e in [*finals, *(e for level in levels for _, e in level)]
            for v in e.GetVariables()
        )
        system = compiled.CompiledSystem(f"{NAME}_{name}", None, len(carried), len(finals), timed)
        unit.attach.append(
            lambda lib: system.set_kernel(
                compiled.kernel(lib, name, len(carried), len(finals), code.constants)
            )
        )
        builder.AddSystem(system)
        builder.Connect(source, system.get_input_port())
        self.loop = system
        return system.get_output_port()

    def _outputs(self) -> list[tuple[str, np.ndarray]]:
        """Every signal by its port name (a source-named signal also by the name it is read
        by), in block order; a port name two blocks export keeps the first."""
        out: dict[str, np.ndarray] = {}
        for block in self.blocks:
            ports = list(block.outputs) + ([block.state.port] if block.state else [])
            for port in ports:
                out.setdefault(port, self.signals[block.name, port])
        for name in self.sources:
            value = self._find(name)
            if value is not None:
                out[name] = value
        for name, source in self.log_sources.items():
            out[name] = self.signals[tuple(source.split("."))]
        return [(k, np.array([as_expression(e) for e in v])) for k, v in out.items()]


def _vars(exprs: np.ndarray) -> list[sym.Variable]:
    return [next(iter(e.GetVariables())) for e in exprs]
