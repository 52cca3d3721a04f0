"""Composes the closed loop of a scenario as a Drake diagram, with a logger on every signal.

Build order, as in Drake's hardware_sim.py: plant → Finalize → blocks → Build. Each law is a
row of :data:`LAWS`: its loop's blocks, in the order they are added, and the source of any
signal that is not the one output port of its name; the :data:`MONITOR` block of every law is
added after the loop. Every block input port is wired to the signal of its name: ``state`` is
the plant's, the others a block's output port.

    desired_trajectory ─ x_d, xd_dot, xd_ddot ─▶ task_space_reference ◀─ state ─ plant
    task_space_reference ─ s, qr_dot, qr_ddot, J ─▶ regressor ─ Y ─▶ controller, Θ̂ estimator
    ξ filter (15) or (5) ─ xi ─▶ controller (and the estimators' gates in the proposed law)
    controller ─ tau_star ─▶ fault_compensation (16) ◀─ delta_hat ─ fault_estimator (18)
    tau_cmd ─▶ [zero_order_hold] ─▶ actuator ─ tau_applied ─▶ plant actuation
    lyapunov_monitor ◀─ state, s, theta_hat, delta_hat, xi

The device's effects (:data:`DEVICE`), each where its scenario section is given: ``sensing``
feeds the controller's blocks (q̃, v̂) in place of the plant's state (the monitor keeps the
true state, and ``task_error`` gives the log the true x and e); ``joint_friction`` feeds the
plant's applied generalized force; ``actuation`` stands between the zero-order hold and the
actuator:

    state ─▶ sensing ─ measured_state ─▶ task_space_reference, regressor
    state ─▶ joint_friction ─ friction_torque ─▶ plant applied generalized force
    tau_cmd ─▶ zero_order_hold ─ tau_held ─▶ actuation ─ tau_sent ─▶ actuator

Law (2) (``ideal``) leaves out the ξ filter, the δ̂ estimator and the compensation; law (6)
(``aux``) uses the auxiliary filter (5) and no δ̂. In the ``sampled`` time model the estimators'
states are discrete at the period and a zero-order hold feeds the actuator (none when the plant
is discrete at the period: its step holds the command). With ``backend:
fused`` the loop's blocks and the monitor are one generated system (``systems/fused.py``), wired
by the same port names; apart, as symbolic blocks, stay the device's blocks (:data:`DEVICE_APART`)
and the actuator behind a hold or the device's actuation. With ``sensing`` the fused blocks read
``measured_state`` where the composed diagram wires the measured state to their ``state`` port,
and ``task_error`` (fused) gives the log's true x and e. ``backend: compiled`` is the same system
with its loop compiled (``systems/compiled.py``).
"""

from __future__ import annotations

import dataclasses as dc
import inspect
import time
from types import ModuleType
from typing import Any

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    MatrixGain,
    VectorLogSink,
    ZeroOrderHold,
)

from satfault_drake.checks import check_against_robot, resolve_backend
from satfault_drake.robot import RobotModel, add_robot
from satfault_drake.scenario import FUSED_BACKENDS, Scenario
from satfault_drake.systems import (
    actuation,
    actuator,
    auxiliary_filter,
    build,
    bumpless_transfer_filter,
    controller,
    desired_trajectory,
    fault_compensation,
    fault_estimator,
    joint_friction,
    lyapunov_monitor,
    parameter_estimator,
    regressor,
    sensing,
    task_error,
    task_space_reference,
)
from satfault_drake.systems.block import Block, State, sample_period
from satfault_drake.systems.compiled import CompiledSystem
from satfault_drake.systems.fused import INPUTS as FUSED_INPUTS
from satfault_drake.systems.fused import NAME as FUSED_NAME
from satfault_drake.systems.fused import FusedPorts, Readout, fused_system


@dc.dataclass(frozen=True)
class Law:
    """A law's blocks (modules with ``declare``) in the order they are added, and the sources
    ("block.port") of the signals that are not the one output port of their name."""

    blocks: tuple[ModuleType, ...]
    sources: dict[str, str]


COMMON = (
    desired_trajectory,
    task_space_reference,
    regressor,
    controller,
    parameter_estimator,
    actuator,
)
LAWS = {
    "ideal": Law(COMMON, {"tau_cmd": "controller.tau_star"}),
    "aux": Law((*COMMON, auxiliary_filter), {"tau_cmd": "controller.tau_star"}),
    "proposed": Law((*COMMON, bumpless_transfer_filter, fault_estimator, fault_compensation), {}),
}
MONITOR = lyapunov_monitor  # every law's; it only observes, and is added after the loop

# The device's effects: scenario section -> the blocks it adds (systems/sensing.py, ...).
DEVICE = {
    "sensing": (sensing, task_error),
    "friction": (joint_friction,),
    "actuation": (actuation,),
}
# Blocks that read the plant's state as the monitor does, not as the controller: they keep
# the true state when the controller's is measured.
TRUE_STATE_READERS = ("lyapunov_monitor", "task_error", "joint_friction", "sensing")
# The device's blocks the fused backends leave apart, as symbolic blocks: the encoders and their
# filter (sampled with the controller), the friction on the plant and the command's delay and
# DAC (after the hold). The controller's blocks then read ``measured_state`` by name.
DEVICE_APART = ("sensing", "joint_friction", "actuation")
# With `sensing`, the log's x and e are the arm's true ones: these "block.port"s, not the
# controller's measured ones.
TRUE_LOG_SOURCES = {"x": "task_error.x_true", "e": "task_error.e_true"}

# The signals of the log (README, "The log a run writes"), in the order they are written.
LOG_SIGNALS = (
    "q", "v", "x", "x_d", "e", "s", "tau_cmd", "tau_applied", "xi", "theta_hat", "delta_hat", "V",
)  # fmt: skip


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


def build_diagram(scenario: Scenario, robot: RobotModel | None = None) -> BuiltDiagram:
    """Builds the scenario's closed loop; first checks the scenario against the robot.

    Raises :class:`~satfault_drake.scenario.ScenarioError` when the scenario does not fit the
    arm (:func:`satfault_drake.checks.check_against_robot`).
    """
    start = time.perf_counter()
    if robot is None:
        robot = RobotModel(scenario.robot)
    check_against_robot(scenario, robot)
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=scenario.robot.plant_time_step)
    plant.set_name("plant")
    if scenario.robot.plant_time_step > 0:  # a discrete plant: its step is a discrete update,
        # computed with the blocks' at the same instant from the same state, and its outputs
        # are its state's (not samples of the last step's)
        plant.SetUseSampledOutputPorts(False)
    add_robot(plant, scenario.robot)
    plant.Finalize()
    plant.SetDefaultPositions(np.asarray(scenario.initial.q, dtype=float))
    law = LAWS[scenario.controller.law]
    period = sample_period(scenario.time_model)
    backend, _ = resolve_backend(scenario.backend)  # (fastest: compiled, or fused)

    def declare(module: ModuleType) -> Block:
        wanted = inspect.signature(module.declare).parameters
        args = {k: robot if k == "robot" else getattr(scenario, k) for k in wanted}
        return module.declare(**args)

    systems: dict[str, object] = {}  # every system added, by name
    blocks: dict[str, object] = {}  # the systems whose input ports are wired by name
    owners: dict[str, object] = {}  # each block's name -> the system carrying its ports

    def add(block: Block) -> None:
        system = builder.AddSystem(build(block, backend, continuous))
        systems[block.name] = blocks[block.name] = owners[block.name] = system

    device = [m for key, ms in DEVICE.items() if getattr(scenario, key) is not None for m in ms]
    declared = [declare(module) for module in (*law.blocks, *device)]
    monitor = declare(MONITOR)
    # Whether the diagram has continuous state (a continuous plant or a continuous block's):
    # without any, the symbolic systems need no constant state and nothing is integrated.
    continuous = scenario.robot.plant_time_step == 0 or any(
        isinstance(b.state, State) and b.state.period is None for b in (*declared, monitor)
    )
    readout = jacobian = loop = None
    if backend in FUSED_BACKENDS:  # one system for the controller and the monitor, wired by the
        # same port names as the blocks; apart, as symbolic blocks: the actuator when a hold or
        # the device's actuation feeds it, and the device's effects on the plant's side
        held = period is not None and scenario.robot.plant_time_step != period
        apart_names = {*DEVICE_APART, *(["actuator"] if held or scenario.actuation else [])}
        apart = [b for b in declared if b.name in apart_names]
        fused = [*(b for b in declared if b not in apart), monitor]
        log_sources: dict[str, str] = {}
        if scenario.sensing is not None:  # the controller's blocks read the measured state
            fused = [b if b.name in TRUE_STATE_READERS else _reading_measured(b) for b in fused]
            log_sources = TRUE_LOG_SOURCES
        # the readout: the log's signals (J apart, for the run guard)
        controller = fused_system(
            fused,
            law.sources,
            period,
            continuous,
            LOG_SIGNALS,
            backend == "compiled",
            builder=builder,
            log_sources=log_sources,
        )
        readout, jacobian, loop = controller.readout, controller.jacobian, controller.loop
        system = controller.ports  # (its systems are the diagram's own)
        systems[FUSED_NAME] = blocks[FUSED_NAME] = system
        owners.update({b.name: system for b in fused})
        declared = apart
    for block in declared:
        add(block)

    def signal(name: str) -> OutputPort | None:
        if name == "state":
            return plant.get_state_output_port()
        if name in law.sources and law.sources[name].split(".")[0] in systems:
            system, port = law.sources[name].split(".")
            return systems[system].GetOutputPort(port)
        found = [s.GetOutputPort(name) for s in systems.values() if s.HasOutputPort(name)]
        if len(found) > 1:
            raise ValueError(f"signal {name!r} has {len(found)} sources; name one in LAWS")
        return found[0] if found else None

    feeds: dict[tuple[str, str], OutputPort] = {}
    if period is not None:  # the sampled command reaches the actuator through a hold; a
        # discrete plant stepping at the period is that hold itself (it reads its actuation at
        # each step and keeps it over the step: a hold before it would delay the command by a
        # period more)
        held = signal("tau_cmd")
        if scenario.robot.plant_time_step != period:
            zoh = systems["zero_order_hold"] = builder.AddSystem(ZeroOrderHold(period, robot.n))
            zoh.set_name("zero_order_hold")
            builder.Connect(held, zoh.get_input_port())
            held = zoh.get_output_port()
        feeds["actuator", "tau_cmd"] = held
        if "actuation" in systems:  # the held command, delayed and quantized
            feeds["actuation", "tau_held"] = held
            feeds["actuator", "tau_cmd"] = systems["actuation"].GetOutputPort("tau_sent")
    _connect_actuation(builder, plant, signal("tau_applied"))
    if backend not in FUSED_BACKENDS:
        add(monitor)
    if "sensing" in systems:  # the controller's blocks see the measured state
        measured = systems["sensing"].GetOutputPort("measured_state")
        for name, system in blocks.items():  # (the fused controller's read it by name)
            if isinstance(system, FusedPorts):
                continue
            if name not in TRUE_STATE_READERS and system.HasInputPort("state"):
                feeds[name, "state"] = measured
    for name, system in blocks.items():
        for port_name, port in _input_ports(system):
            source = feeds.get((name, port_name)) or signal(port_name)
            if source is None:
                raise ValueError(f"{name}.{port_name}: no signal of that name to wire")
            builder.Connect(source, port)
    if "joint_friction" in systems:
        builder.Connect(
            systems["joint_friction"].GetOutputPort("friction_torque"),
            plant.get_applied_generalized_force_input_port(),
        )

    # Loggers on a fixed publish period; laws without ξ or δ̂ log zeros there.
    logged = {}
    for name in ("xi", "delta_hat"):
        if signal(name) is None and readout is None:  # (fused: zeros in the log's collection)
            source = builder.AddSystem(ConstantVectorSource(np.zeros(robot.n)))
            source.set_name(f"no_{name}")
            logged[name] = source.get_output_port()
    loggers = {}
    if "task_error" in systems:  # the true x and e, not the controller's measured ones
        for name, source in TRUE_LOG_SOURCES.items():
            block, port = source.split(".")
            logged[name] = systems[block].GetOutputPort(port)
    if readout is not None:  # the fused controller's inputs; its signals come from them
        logged[FUSED_INPUTS] = systems[FUSED_NAME].GetOutputPort(FUSED_INPUTS)
    for name in ("state", *LOG_SIGNALS[2:], *([FUSED_INPUTS] if readout else [])):
        port = logged.get(name) or signal(name)
        if readout is not None and name != FUSED_INPUTS:
            if name == "state" or port is None or systems[FUSED_NAME].owns(port):
                continue  # computed by the readout from the logged inputs (the state in them)
        logger = LogVectorOutput(port, builder, scenario.log_period)
        logger.set_name(f"log_{name}")
        loggers[name] = logger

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
        loop=loop,
    )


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


def _input_ports(system: Any) -> list[tuple[str, InputPort]]:
    """A system's input ports by name (the fused controller's: those of its systems that take
    the signals it does not compute)."""
    if isinstance(system, FusedPorts):
        return list(system.inputs.items())
    ports = [system.get_input_port(k) for k in range(system.num_input_ports())]
    return [(port.get_name(), port) for port in ports]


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
