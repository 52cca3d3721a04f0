"""Composes the closed loop of a scenario as a Drake diagram, with a logger on every signal.

Build order, as in Drake's hardware_sim.py and manipulation's MakeHardwareStation, in public
steps: :func:`add_plant` (plant → Finalize), :func:`declare_blocks` (the law's loop, the
device's effects, the user's extra blocks, the law's monitor), :func:`add_blocks` (each on the
scenario's backend), :func:`connect_by_name` (every block input port wired to the signal of its
name: ``state`` is the plant's, the others a block's output port), :func:`add_loggers`, then a
``prebuild`` callback and Build. The law (:class:`satfault_drake.laws.Law`) gives its loop's
blocks in the order they are added, and the source of any signal that is not the one output
port of its name; its monitor is added after the loop.

    desired_trajectory ─ x_d, xd_dot, xd_ddot ─▶ task_space_reference ◀─ state ─ plant
    task_space_reference ─ s, qr_dot, qr_ddot, J ─▶ regressor ─ Y ─▶ controller, Θ̂ estimator
    ξ filter (15) or (5) ─ xi ─▶ controller (and the estimators' gates in the proposed law)
    controller ─ tau_star ─▶ fault_compensation (16) ◀─ delta_hat ─ fault_estimator (18)
    tau_cmd ─▶ [zero_order_hold] ─▶ actuator ─ tau_applied ─▶ plant actuation
    lyapunov_monitor ◀─ state, s, theta_hat, delta_hat, xi

The device's effects (:data:`DEVICE`), each where its scenario section is given (a block
declaring :attr:`~satfault_drake.systems.block.Block.true_state` reads the plant's true
state, one declaring ``forces`` acts on the plant): ``sensing`` feeds the controller's blocks
(q̃, v̂) in place of the plant's state (the monitor keeps the true state, and ``task_error``
gives the log the true x and e); ``joint_friction`` feeds the plant's applied generalized
force; ``actuation`` stands between the zero-order hold and the actuator:

    state ─▶ sensing ─ measured_state ─▶ task_space_reference, regressor
    state ─▶ joint_friction ─ friction_torque ─▶ plant applied generalized force
    tau_cmd ─▶ zero_order_hold ─ tau_held ─▶ actuation ─ tau_sent ─▶ actuator

Law (2) (``ideal``) leaves out the ξ filter, the δ̂ estimator and the compensation; law (6)
(``aux``) uses the auxiliary filter (5) and no δ̂. In the ``sampled`` time model the estimators'
states are discrete at the period and a zero-order hold feeds the actuator (none when the plant
is discrete at the period: its step holds the command). With ``backend:
fused`` the loop's blocks and the monitor are one generated system (``systems/fused.py``), wired
by the same port names; apart, as symbolic blocks, stay the device's blocks, the user's
extra blocks and the actuator behind a hold or the device's actuation. With ``sensing`` the
fused blocks read ``measured_state`` where the composed diagram wires the measured state to
their ``state`` port, and ``task_error`` (fused) gives the log's true x and e. ``backend:
compiled`` is the same system with its loop compiled (``systems/compiled.py``).
"""

from __future__ import annotations

import dataclasses as dc
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    InputPort,
    OutputPort,
    System,
    TriggerType,
)
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    LogVectorOutput,
    MatrixGain,
    PassThrough,
    VectorLogSink,
    ZeroOrderHold,
)

from satfault_drake.checks import check_against_robot
from satfault_drake.files import check_argument, drake_errors
from satfault_drake.laws import Law, law_of
from satfault_drake.robot import RobotModel, add_robot
from satfault_drake.scenario import Scenario, ScenarioError, check_scenario_argument
from satfault_drake.systems import (
    actuation,
    build,
    joint_friction,
    sensing,
    task_error,
)
from satfault_drake.systems.backends import Backend, backend_of
from satfault_drake.systems.block import Block, Setup, State, sample_period
from satfault_drake.systems.compiled import CompiledSystem
from satfault_drake.systems.fused import INPUTS as FUSED_INPUTS
from satfault_drake.systems.fused import NAME as FUSED_NAME
from satfault_drake.systems.fused import FusedPorts, Readout

# The device's effects: scenario section -> the blocks it adds (systems/sensing.py, ...).
DEVICE = {
    "sensing": (sensing.declare, task_error.declare),
    "friction": (joint_friction.declare,),
    "actuation": (actuation.declare,),
}

# The halves of the closed loop build_diagram builds besides the whole (HALVES[0]), as
# manipulation's MakeHardwareStation(hardware=True) puts drivers where the plant was: the
# `controller` half (the law's blocks but the actuator, and the monitor; the device's status
# enters as the diagram's input ports `state` and `tau_applied`, the command leaves as its
# output `tau_cmd`) and the `device` half (the plant, the actuator and the device's sensing and
# friction; the command enters as the input port `tau_cmd`, the outputs are `state`,
# `measured_state` and `tau_applied`). satfault_drake/device/ runs them as two processes over
# LCM.
HALVES = ("both", "controller", "device")
# The signals each half takes from the other: its exported input ports, by signal name.
HALF_INPUTS = {"controller": ("state", "tau_applied"), "device": ("tau_cmd",)}
# The device's blocks the device half leaves out: the log's true x and e are the controller's
# to log, and the command's delay is the two processes' own.
NOT_ON_THE_DEVICE = ("task_error", "actuation")

# The standard signals of the log (README, "The log a run writes"), in the order they are
# written, with their sizes (n joints, p task axes, w parameters, 1); a signal the diagram
# lacks (the law has no ξ, say) is logged as zeros. Blocks' own ``logged`` signals follow.
LOG_SIGNALS = (
    "q", "v", "x", "x_d", "e", "s", "tau_cmd", "tau_applied", "xi", "theta_hat", "delta_hat", "V",
)  # fmt: skip
LOG_SIZES = {
    "q": "n", "v": "n", "x": "p", "x_d": "p", "e": "p", "s": "n", "tau_cmd": "n",
    "tau_applied": "n", "xi": "n", "theta_hat": "w", "delta_hat": "n", "V": "1",
}  # fmt: skip
# The signal the actuator's command comes through in the sampled time model (the hold's), and
# the one the device's actuation sends on (systems/actuation.py).
HELD, SENT = "tau_held", "tau_sent"

# A block as a user gives it: declared, or its ``declare(setup)``.
BlockLike = Block | Callable[[Setup], Block]


@dc.dataclass
class BuiltDiagram:
    """A built closed loop: the diagram, its plant, its blocks by name and its loggers."""

    diagram: Diagram
    plant: MultibodyPlant
    robot: RobotModel
    scenario: Scenario
    systems: dict[str, object]
    # Each block's name -> the system carrying its ports (itself, or the fused controller).
    owners: dict[str, object]
    # One logger per logged port; "state" holds (q, v), the others one signal each.
    loggers: dict[str, VectorLogSink]
    build_s: float
    # backend fused: the signals the fused controller computes, from its logged inputs, and J
    # alone (the run guard's)
    readout: Readout | None = None
    jacobian: Readout | None = None
    # backend compiled, a continuous controller: the system computed in Python at every
    # derivative evaluation (simulate.py's run guard counts evaluations there)
    loop: CompiledSystem | None = None
    # the law, and every block declared (the loop's, the device's, the extra ones, the monitor)
    law: Law | None = None
    blocks: list[Block] = dc.field(default_factory=list)
    # the log's signals beyond the standard ones (LOG_SIGNALS), in order
    extra_signals: tuple[str, ...] = ()

    def port(self, name: str) -> OutputPort:
        """The output port carrying the signal ``name`` in the diagram (``state``: the
        plant's; on the fused backends the fused controller's exported ports: its states and
        its command).

        Args:
            name: a signal's name (a block's output port name, or a law's source name).

        Returns:
            The port.

        Raises:
            KeyError: no port of the diagram carries it (on the fused backends most signals
                exist only in the readout: use :meth:`value`).
        """
        found = _signal(self.plant, self.systems, self.law.sources if self.law else {}, name)
        if found is None:
            raise KeyError(f"no port carries signal {name!r} (BuiltDiagram.value computes it)")
        return found

    def value(self, name: str, root_context: Context) -> np.ndarray:
        """The value of the signal ``name`` at ``root_context`` (the simulator's), on every
        backend: from its port, or from the fused controller's readout.

        Args:
            name: a signal's name (``state``, ``s``, ``V``, a block's output port...).
            root_context: the diagram's context.

        Returns:
            The signal's vector.

        Raises:
            KeyError: no block outputs a signal of that name (on the fused backends: none the
                readout computes, the log's signals and J).
        """
        try:
            port = self.port(name)
        except KeyError:
            if self.readout is None:
                raise
            port = None
        if port is not None and (self.readout is None or not _fused_owns(self, port)):
            context = port.get_system().GetMyContextFromRoot(root_context)
            return np.asarray(port.Eval(context))
        inputs = self.systems[FUSED_NAME].GetOutputPort(FUSED_INPUTS)  # type: ignore[attr-defined]
        fused = inputs.Eval(inputs.get_system().GetMyContextFromRoot(root_context))
        for readout in (self.readout, self.jacobian):
            if readout is not None and name in dict(readout.signals):
                return readout.at(root_context.get_time(), fused)[name]
        raise KeyError(
            f"signal {name!r}: not a port of the diagram, nor one the fused controller's readout "
            "computes (the log's signals and J)"
        )


def _fused_owns(built: BuiltDiagram, port: OutputPort) -> bool:
    fused = built.systems.get(FUSED_NAME)
    return isinstance(fused, FusedPorts) and fused.owns(port)


def add_plant(builder: DiagramBuilder, scenario: Scenario) -> MultibodyPlant:
    """Adds the arm's MultibodyPlant (named ``plant``), finalized, at its start positions.

    Args:
        builder: the diagram's builder.
        scenario: gives ``robot`` (the URDF, the plant's time step) and ``initial.q``.

    Returns:
        The plant.
    """
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=scenario.robot.plant_time_step)
    plant.set_name("plant")
    if scenario.robot.plant_time_step > 0:  # a discrete plant: its step is a discrete update,
        # computed with the blocks' at the same instant from the same state, and its outputs
        # are its state's (not samples of the last step's)
        plant.SetUseSampledOutputPorts(False)
    add_robot(plant, scenario.robot)
    plant.Finalize()
    plant.SetDefaultPositions(np.asarray(scenario.initial.q, dtype=float))
    return plant


def declare_blocks(
    scenario: Scenario,
    robot: RobotModel,
    law: Law,
    extra_blocks: Sequence[BlockLike] = (),
) -> tuple[list[Block], Block | None]:
    """The blocks of the closed loop, declared: the law's, the device's effects where the
    scenario has their section (:data:`DEVICE`), the ``extra_blocks``; and the law's monitor.

    Args:
        scenario: the scenario.
        robot: its arm.
        law: the law.
        extra_blocks: more blocks (declared, or their ``declare(setup)``).

    Returns:
        The loop's blocks in the order they are added, and the monitor (None without one).
    """
    setup = Setup(scenario, robot)
    blocks = [*law.declare(setup), *_device(setup), *_extra(setup, extra_blocks)]
    return blocks, law.monitor(setup) if law.monitor is not None else None


def _device(setup: Setup) -> list[Block]:
    """The device's blocks, where the scenario has their section."""
    scenario = setup.scenario
    return [
        d(setup) for key, ds in DEVICE.items() if getattr(scenario, key) is not None for d in ds
    ]


def _extra(setup: Setup, extra_blocks: Sequence[BlockLike]) -> list[Block]:
    return [b if isinstance(b, Block) else b(setup) for b in extra_blocks]


def add_blocks(
    builder: DiagramBuilder, blocks: Sequence[Block], backend: str | Backend, continuous: bool
) -> dict[str, System]:
    """Adds each block, built alone on ``backend`` (as a fusing backend builds a block it
    leaves apart: ``symbolic``), to the builder.

    Args:
        builder: the diagram's builder.
        blocks: the declared blocks.
        backend: the backend they are built on (a :class:`Backend` or its name).
        continuous: whether the diagram has continuous state (see systems/symbolic.py).

    Returns:
        The systems, by block name.
    """
    return {b.name: builder.AddSystem(build(b, backend, continuous)) for b in blocks}


def input_ports(system: Any) -> list[tuple[str, InputPort]]:
    """A system's input ports by name (the fused controller's: those of its systems that take
    the signals it does not compute)."""
    if isinstance(system, FusedPorts):
        return list(system.inputs.items())
    ports = [system.get_input_port(k) for k in range(system.num_input_ports())]
    return [(port.get_name(), port) for port in ports]


def _signal(
    plant: MultibodyPlant | None,
    systems: dict[str, Any],
    sources: dict[str, str],
    name: str,
    outside: dict[str, OutputPort] | None = None,
) -> OutputPort | None:
    """The output port of the signal ``name``: one from outside the blocks (a half's input),
    the plant's state, a law's source, or the one output port of that name."""
    if outside and name in outside:
        return outside[name]
    if name == "state" and plant is not None:
        return plant.get_state_output_port()
    if name in sources and sources[name].split(".")[0] in systems:
        system, port = sources[name].split(".")
        return systems[system].GetOutputPort(port)
    found = [s.GetOutputPort(name) for s in systems.values() if s.HasOutputPort(name)]
    if len(found) > 1:
        raise ValueError(f"signal {name!r} has {len(found)} sources; name one in the law's sources")
    return found[0] if found else None


def connect_by_name(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    systems: dict[str, Any],
    sources: dict[str, str] | None = None,
    feeds: dict[tuple[str, str], OutputPort] | None = None,
    outside: dict[str, OutputPort] | None = None,
) -> None:
    """Wires every input port of ``systems`` to the output port of the signal of its name:
    ``state`` the plant's, a name in ``sources`` ("block.port"), else the one output port of
    that name among ``systems``; ``feeds`` gives (system name, port name) a source of its own.

    Args:
        builder: the diagram's builder.
        plant: the plant.
        systems: the systems whose input ports are wired, by name (their outputs are the
            signals).
        sources: the law's sources.
        feeds: explicit sources.
        outside: signals from outside the blocks, by name (a half's exported inputs).

    Raises:
        ValueError: an input has no signal of its name, or a signal has several sources.
    """
    for name, system in systems.items():
        for port_name, port in input_ports(system):
            source = (feeds or {}).get((name, port_name)) or _signal(
                plant, systems, sources or {}, port_name, outside
            )
            if source is None:
                raise ValueError(f"{name}.{port_name}: no signal of that name to wire")
            builder.Connect(source, port)


@drake_errors  # (a failed Drake check: DrakeAssertionError, never SystemExit)
def build_diagram(
    scenario: Scenario,
    robot: RobotModel | None = None,
    *,
    law: Law | None = None,
    extra_blocks: Sequence[BlockLike] = (),
    prebuild: Callable[[DiagramBuilder, dict[str, Any]], None] | None = None,
    half: str = "both",
) -> BuiltDiagram:
    """Builds the scenario's closed loop, or one of its :data:`HALVES`; first checks the
    scenario against the robot.

    Args:
        scenario: the scenario (:func:`~satfault_drake.scenario.load_scenario`); its fields are
            checked as a loaded scenario's are, numpy numbers and arrays made Python's.
        robot: its arm (built from ``scenario.robot`` unless given).
        law: the law (default: the one ``scenario.controller.law`` names); its gains are
            ``scenario.controller.gains``, which must be of its gains type.
        extra_blocks: blocks added to the loop (declared, or their ``declare(setup)``), wired
            by port name like the others; their ``logged`` signals go into the log, their
            ``forces`` onto the plant. On the fused backends they stay apart, as symbolic
            blocks.
        prebuild: called with the builder and the systems by name (``plant`` among them)
            before the diagram is built, to add and connect systems of one's own (a port
            exported with ``builder.ExportOutput`` is then the diagram's).
        half: ``both`` (the simulated closed loop), ``controller`` or ``device`` (the halves
            the two processes of satfault_drake/device/ run, from the same blocks and wiring;
            see :data:`HALVES`). A half needs the ``sampled`` time model; ``extra_blocks`` are
            the whole loop's only.

    Returns:
        The built diagram. The controller half's loggers log on a forced publish (its process
        forces one at each logged status); the device half has none, and no plant is in the
        controller half (``plant`` is then None).

    Raises:
        ScenarioError: an argument or a field that is not allowed, an unknown ``half`` or a
            half of a continuous-time scenario, the scenario does not fit the arm
            (:func:`satfault_drake.checks.check_against_robot`), or its gains are not of the
            law's gains type; one line.
    """
    start = time.perf_counter()
    check_scenario_argument(scenario, "build_diagram")
    check_argument(
        "build_diagram",
        "robot",
        robot,
        robot is None or isinstance(robot, RobotModel),
        "None, or the RobotModel of the scenario's robot",
        ScenarioError,
    )
    check_argument(
        "build_diagram",
        "half",
        half,
        half in HALVES and (half == "both" or scenario.time_model.kind == "sampled"),
        f"one of {', '.join(HALVES)}; a half needs the sampled time model",
        ScenarioError,
    )
    if robot is None:
        robot = RobotModel(scenario.robot)
    if law is None:
        law = law_of(scenario)
    if not isinstance(scenario.controller.gains, law.gains):
        raise ScenarioError(
            f"controller.gains: a {type(scenario.controller.gains).__name__}; law {law.name} "
            f"reads a {law.gains.__name__} (set scenario.controller.gains to one)"
        )
    check_against_robot(scenario, robot)
    builder = DiagramBuilder()
    plant = add_plant(builder, scenario) if half != "controller" else None
    period = sample_period(scenario.time_model)
    backend, _ = backend_of(scenario.backend).resolve()  # (fastest: compiled, or fused)
    # The device's blocks are never fused (a fusing backend fuses the controller's): each is
    # built alone, as the backend builds a block (symbolic ones for the fused backends).
    fuses = backend.fuses and half != "device"
    # a half's signals from the other half: each a pass-through, its input the diagram's
    outside: dict[str, OutputPort] = {}
    for name in HALF_INPUTS.get(half, ()):
        through = builder.AddSystem(PassThrough(2 * robot.n if name == "state" else robot.n))
        through.set_name(f"{name}_in")
        builder.ExportInput(through.get_input_port(), name)
        outside[name] = through.get_output_port()

    setup = Setup(scenario, robot)
    device, extras = _device(setup), _extra(setup, extra_blocks)
    loop = law.declare(setup)
    if half == "controller":  # the actuator and the device's effects are the device's
        declared = [b for b in loop if "tau_applied" not in b.outputs]
    elif half == "device":
        declared = [b for b in loop if "tau_applied" in b.outputs]
        declared += [b for b in device if b.name not in NOT_ON_THE_DEVICE]
    else:
        declared = [*loop, *device, *extras]
    monitor = law.monitor(setup) if law.monitor is not None and half != "device" else None
    everything = [*declared, *([monitor] if monitor else [])]
    # Whether the diagram has continuous state (a continuous plant or a continuous block's):
    # without any, the symbolic systems need no constant state and nothing is integrated.
    continuous = (plant is not None and scenario.robot.plant_time_step == 0) or any(
        isinstance(b.state, State) and b.state.period is None for b in everything
    )
    measured = any("measured_state" in b.outputs for b in declared)
    log_sources = {k: f"{b.name}.{p}" for b in declared for k, p in b.log_as.items()}
    logged_extra = tuple(
        dict.fromkeys(k for b in everything for k in b.logged if k not in LOG_SIGNALS)
    )

    systems: dict[str, Any] = {}  # every system added, by name
    blocks: dict[str, Any] = {}  # the systems whose input ports are wired by name
    owners: dict[str, Any] = {}  # each block's name -> the system carrying its ports
    readout = jacobian = compiled_loop = None
    fused_names: set[str] = set()
    if fuses:  # one system for the controller and the monitor, wired by the
        # same port names as the blocks; apart, as symbolic blocks: the actuator when a hold or
        # the device's actuation feeds it, the blocks declared apart or acting on the plant,
        # and the extra blocks
        held = period is not None and scenario.robot.plant_time_step != period
        apart = [b for b in declared if b.apart or b.forces or any(b is e for e in extras)]
        if held or scenario.actuation is not None:
            apart += [b for b in declared if "tau_applied" in b.outputs and b not in apart]
        fused = [*(b for b in declared if b not in apart), *([monitor] if monitor else [])]
        if measured:  # the controller's blocks read the measured state
            fused = [b if b.true_state else _reading_measured(b) for b in fused]
        # the readout: the log's signals (J apart, for the run guard)
        controller = backend.controller(
            fused,
            law.sources,
            period,
            continuous,
            (*LOG_SIGNALS, *logged_extra),
            builder=builder,
            log_sources=log_sources,
        )
        readout, jacobian = controller.readout, controller.jacobian
        compiled_loop = controller.loop
        system = controller.ports  # (its systems are the diagram's own)
        systems[FUSED_NAME] = blocks[FUSED_NAME] = system
        owners.update({b.name: system for b in fused})
        fused_names = {b.name for b in fused}
        declared = [b for b in declared if b in apart]
    added = add_blocks(builder, declared, backend, continuous)
    systems.update(added)
    blocks.update(added)
    owners.update(added)

    def signal(name: str) -> OutputPort | None:
        return _signal(plant, systems, law.sources, name, outside)

    feeds: dict[tuple[str, str], OutputPort] = {}
    actuators = [b.name for b in everything if "tau_applied" in b.outputs]
    if half == "controller":  # the command leaves for the device, which holds it
        builder.ExportOutput(signal("tau_cmd"), "tau_cmd")
    elif half == "device":  # the held command arrives; the arm's state leaves
        assert plant is not None
        builder.ExportOutput(plant.get_state_output_port(), "state")
        builder.ExportOutput(signal("tau_applied"), "tau_applied")
    if period is not None and half == "both":  # the sampled command reaches the actuator
        # through a hold; a discrete plant stepping at the period is that hold itself (it
        # reads its actuation at each step and keeps it over the step: a hold before it would
        # delay the command by a period more)
        held_port = signal("tau_cmd")
        if scenario.robot.plant_time_step != period:
            zoh = systems["zero_order_hold"] = builder.AddSystem(ZeroOrderHold(period, robot.n))
            zoh.set_name("zero_order_hold")
            builder.Connect(held_port, zoh.get_input_port())
            held_port = zoh.get_output_port()
        sent = signal(SENT)  # the held command, delayed and quantized by the device
        for name in actuators:
            if name not in fused_names:
                feeds[name, "tau_cmd"] = sent if sent is not None else held_port
        for name, system in blocks.items():
            if any(port_name == HELD for port_name, _ in input_ports(system)):
                feeds[name, HELD] = held_port
    if plant is not None:
        _connect_actuation(builder, plant, signal("tau_applied"))
    if monitor is not None and not fuses:
        owners[monitor.name] = systems[monitor.name] = blocks[monitor.name] = builder.AddSystem(
            build(monitor, backend, continuous)
        )
    if measured:  # the controller's blocks see the measured state
        measured_port = signal("measured_state")
        true_readers = {b.name for b in everything if b.true_state}
        for name, system in blocks.items():  # (the fused controller's read it by name)
            if isinstance(system, FusedPorts):
                continue
            if name not in true_readers and system.HasInputPort("state"):
                feeds[name, "state"] = measured_port
    connect_by_name(builder, plant, blocks, law.sources, feeds, outside)
    forces = [
        systems[b.name].GetOutputPort(port)
        for b in everything
        if b.name in systems and not isinstance(systems[b.name], FusedPorts)
        for port in b.forces
    ]
    if forces:
        assert plant is not None  # (the blocks acting on the arm are the device's)
    if len(forces) == 1:
        builder.Connect(forces[0], plant.get_applied_generalized_force_input_port())
    elif forces:  # several forces on the arm: their sum
        total = systems["generalized_forces"] = builder.AddSystem(Adder(len(forces), robot.n))
        total.set_name("generalized_forces")
        for k, port in enumerate(forces):
            builder.Connect(port, total.get_input_port(k))
        builder.Connect(total.get_output_port(), plant.get_applied_generalized_force_input_port())

    if half == "device":  # the state the device reports: the encoders' or the plant's
        builder.ExportOutput(signal("measured_state") or signal("state"), "measured_state")
        loggers: dict[str, VectorLogSink] = {}
    else:
        loggers = add_loggers(
            builder, plant, systems, law.sources, scenario, robot.n, readout, log_sources,
            logged_extra, outside=outside, forced=half == "controller",
        )  # fmt: skip
    if prebuild is not None:
        prebuild(builder, {"plant": plant, **systems})
    diagram = builder.Build()
    diagram.set_name(scenario.name)
    return BuiltDiagram(
        diagram=diagram,
        plant=plant,
        robot=robot,
        scenario=scenario,
        systems=systems,
        owners=owners,
        loggers=loggers,
        build_s=time.perf_counter() - start,
        readout=readout,
        jacobian=jacobian,
        loop=compiled_loop,
        law=law,
        blocks=everything,
        extra_signals=logged_extra,
    )


def add_loggers(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    systems: dict[str, Any],
    sources: dict[str, str],
    scenario: Scenario,
    n: int,
    readout: Readout | None = None,
    log_sources: dict[str, str] | None = None,
    extra: Sequence[str] = (),
    *,
    outside: dict[str, OutputPort] | None = None,
    forced: bool = False,
) -> dict[str, VectorLogSink]:
    """Adds a logger, on the scenario's fixed log period, for the plant's state and each
    signal of the log (:data:`LOG_SIGNALS`, then ``extra``); a standard ξ or δ̂ the diagram
    lacks is logged as zeros.

    Args:
        builder: the diagram's builder.
        plant: the plant.
        systems: the systems by name.
        sources: the law's sources.
        scenario: gives ``log_period``.
        n: the number of joints.
        readout: the fused controller's readout (its signals are computed from its logged
            inputs, not logged).
        log_sources: "block.port" sources of standard signals in place of their own.
        extra: more signals to log, by name.
        outside: signals from outside the blocks, by name (a half's exported inputs).
        forced: log on a forced publish instead of the fixed period (the controller half's
            process forces one at each logged status).

    Returns:
        The loggers by signal name (``state`` for (q, v)).
    """
    logged: dict[str, OutputPort] = {}
    for name in ("xi", "delta_hat"):
        if _signal(plant, systems, sources, name, outside) is None and readout is None:
            # (fused: zeros in the log's collection)
            source = builder.AddSystem(ConstantVectorSource(np.zeros(n)))
            source.set_name(f"no_{name}")
            logged[name] = source.get_output_port()
    for name, source in (log_sources or {}).items():
        block, port = source.split(".")
        if block in systems:
            logged[name] = systems[block].GetOutputPort(port)
    if readout is not None:  # the fused controller's inputs; its signals come from them
        logged[FUSED_INPUTS] = systems[FUSED_NAME].GetOutputPort(FUSED_INPUTS)
    loggers = {}
    for name in ("state", *LOG_SIGNALS[2:], *extra, *([FUSED_INPUTS] if readout else [])):
        port = logged.get(name) or _signal(plant, systems, sources, name, outside)
        if readout is not None and name != FUSED_INPUTS:
            if name == "state" or port is None or systems[FUSED_NAME].owns(port):
                continue  # computed by the readout from the logged inputs (the state in them)
        if port is None:
            continue  # (zeros in the log's collection)
        if forced:
            logger = LogVectorOutput(port, builder, {TriggerType.kForced}, 0.0)
        else:
            logger = LogVectorOutput(port, builder, scenario.log_period)
        logger.set_name(f"log_{name}")
        loggers[name] = logger
    return loggers


def _reading_measured(block: Block) -> Block:
    """The block with its ``state`` input read from ``measured_state`` (the fused backends,
    with ``sensing:``; the composed diagram wires the same port to it instead)."""
    if "state" not in block.inputs:
        return block
    inputs = {"measured_state" if k == "state" else k: size for k, size in block.inputs.items()}

    def equation(ops, u, x, t):  # noqa: ANN001, ANN202
        renamed = {"state" if k == "measured_state" else k: v for k, v in u.items()}
        return block.equation(ops, renamed, x, t)

    return dc.replace(block, inputs=inputs, equation=equation)


def _connect_actuation(builder: DiagramBuilder, plant: MultibodyPlant, tau: OutputPort) -> None:
    """Feeds joint torques to the plant, mapping them to actuator order when the URDF's differ."""
    B = plant.MakeActuationMatrix()  # v = B u
    if np.array_equal(B, np.eye(B.shape[0])):
        builder.Connect(tau, plant.get_actuation_input_port())
        return
    gain = builder.AddSystem(MatrixGain(B.T))  # B is a permutation: u = Bᵀ τ
    gain.set_name("joint_to_actuator_order")
    builder.Connect(tau, gain.get_input_port())
    builder.Connect(gain.get_output_port(), plant.get_actuation_input_port())
