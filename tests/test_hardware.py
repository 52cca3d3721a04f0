"""The device's effects (systems/sensing.py, joint_friction.py, actuation.py), each against its
definition on both backends, and the hardware scenarios against today's Touch runs.

A sampled block is stepped by a Simulator on the block alone: before the update at t_k its
input is set to the k-th sample and its output read (what the controller's sample at t_k
sees), then the Simulator advances past t_k.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import scenario_path
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ZeroOrderHold

from satfault_drake import golden
from satfault_drake.diagram import build_diagram
from satfault_drake.ops import NUMERIC, SYMBOLIC
from satfault_drake.robot import RobotModel
from satfault_drake.scenario import (
    ActuationConfig,
    ActuatorConfig,
    FrictionConfig,
    InitialConfig,
    ScenarioError,
    SensingConfig,
    TimeModelConfig,
    load_scenario,
)
from satfault_drake.simulate import run_simulation
from satfault_drake.systems import (
    BACKENDS,
    BLOCK_BACKENDS,
    Setup,
    actuation,
    build,
    joint_friction,
    sensing,
)

backends = pytest.mark.parametrize("backend", list(BLOCK_BACKENDS))
SCENARIO_BACKENDS = list(BACKENDS)
FUSED_BACKENDS = [name for name, b in BACKENDS.items() if b.fuses]
T = 0.001
SAMPLED = TimeModelConfig(kind="sampled", period=T)


def stepped(system, port_in: str, port_out: str, samples: list[np.ndarray]) -> np.ndarray:
    """The output seen at each t_k = kT with the input at its k-th sample (see the module)."""
    context = system.CreateDefaultContext()
    system.GetInputPort(port_in).FixValue(context, np.asarray(samples[0], dtype=float))
    simulator = Simulator(system, context)
    simulator.Initialize()
    seen = []
    for k, value in enumerate(samples):
        root = simulator.get_mutable_context()
        system.GetInputPort(port_in).FixValue(root, np.asarray(value, dtype=float))
        seen.append(system.GetOutputPort(port_out).Eval(root).copy())
        simulator.AdvanceTo((k + 0.5) * T)
    return np.array(seen)


# ---- quantization (ops) ------------------------------------------------------------------


def test_quantize_rounds_to_the_nearest_step_on_both_ops():
    import pydrake.symbolic as sym

    step = np.array([0.5, 0.0, 2.0])
    x = np.array([0.74, 0.123456, -3.1])
    expected = np.array([0.5, 0.123456, -4.0])  # 0.74 → 1.48 steps → 1; Δ = 0: x; −1.55 → −2
    np.testing.assert_array_equal(NUMERIC.quantize(x, step), expected)
    env = {}
    variables = [sym.Variable(f"x{i}") for i in range(3)]
    for v, value in zip(variables, x, strict=True):
        env[v] = value
    exprs = SYMBOLIC.quantize(np.array([sym.Expression(v) for v in variables]), step)
    np.testing.assert_array_equal([e.Evaluate(env) for e in exprs], expected)
    # Halves go up, as ⌊x/Δ + ½⌋ says (numpy's round would go to even).
    np.testing.assert_array_equal(NUMERIC.quantize(np.array([0.25, -0.25]), 0.5), [0.5, 0.0])


# ---- sensing -----------------------------------------------------------------------------


def sensor(backend, counts, cutoff=math.inf, order=1, velocity="difference", q0=(0.0, 0.0)):
    config = SensingConfig(
        counts_per_revolution=list(counts), velocity=velocity, cutoff_hz=cutoff, order=order
    )
    initial = InitialConfig(q=list(q0), v=[0.0, 0.0])
    return build(
        sensing.declare(Setup.of(sensing=config, initial=initial, time_model=SAMPLED)), backend
    )


def states(q: np.ndarray, v: np.ndarray | None = None) -> list[np.ndarray]:
    v = np.zeros_like(q) if v is None else v
    return [np.concatenate([a, b]) for a, b in zip(q, v, strict=True)]


@backends
def test_encoder_quantizes_to_its_counts_per_revolution(backend):
    counts = [1000.0, 0.0]  # Δ = 2π/1000 on joint 0; joint 1 exact
    delta = 2 * math.pi / 1000
    q = np.array([[0.4 * delta, 0.3], [0.6 * delta, -0.2], [-2.51 * delta, 1e-9], [7 * delta, 0]])
    seen = stepped(sensor(backend, counts), "state", "measured_state", states(q))
    np.testing.assert_allclose(seen[:, 0], np.array([0, 1, -3, 7]) * delta, rtol=1e-14)
    np.testing.assert_array_equal(seen[:, 1], q[:, 1])
    # The velocity is the differentiated quantized position (cut-off ∞: α = 1, no filter).
    np.testing.assert_allclose(seen[1:, 2], np.diff(seen[:, 0]) / T, rtol=1e-9, atol=1e-9)


@backends
@pytest.mark.parametrize("order", [1, 2])
def test_velocity_filter_on_a_ramp_converges_to_its_slope(backend, order):
    rate, cutoff = 0.3, 50.0
    alpha = 1 - math.exp(-2 * math.pi * cutoff * T)
    k = np.arange(400)
    q = np.column_stack([rate * k * T, -rate * k * T])
    seen = stepped(sensor(backend, [0, 0], cutoff, order), "state", "measured_state", states(q))
    d = np.r_[0.0, np.full(k.size - 1, rate)]  # the differences: 0 at k = 0, then the slope
    first = np.zeros(k.size)  # v̂[k] = v̂[k−1] + α(d[k] − v̂[k−1]), v̂[−1] = 0
    for i in range(k.size):
        first[i] = (first[i - 1] if i else 0.0) + alpha * (d[i] - (first[i - 1] if i else 0.0))
    if order == 1:
        np.testing.assert_allclose(seen[:, 2], first, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(seen[1:, 2], rate * (1 - (1 - alpha) ** k[1:]), rtol=1e-9)
    # Either order reaches the slope (no steady-state error on a ramp), on both joints.
    np.testing.assert_allclose(seen[-1, 2:], [rate, -rate], rtol=1e-6)
    assert np.all(np.diff(seen[:, 2]) >= -1e-12)  # monotone: no overshoot


@backends
@pytest.mark.parametrize("order", [1, 2])
def test_velocity_filter_step_response(backend, order):
    """A position step h at k = 1 is an impulse h/T of the difference: the filter's response
    integrates to h (unit DC gain) and decays, the first-order one as α(1 − α)^(k−1) h/T."""
    h, cutoff = 0.01, 20.0
    alpha = 1 - math.exp(-2 * math.pi * cutoff * T)
    k = np.arange(1500)
    q = np.column_stack([np.where(k >= 1, h, 0.0), np.zeros(k.size)])
    seen = stepped(sensor(backend, [0, 0], cutoff, order), "state", "measured_state", states(q))
    v = seen[:, 2]
    assert v[0] == 0.0
    np.testing.assert_allclose(v.sum() * T, h, rtol=1e-6)
    if order == 1:
        np.testing.assert_allclose(v[1:], alpha * (1 - alpha) ** (k[1:] - 1) * h / T, rtol=1e-9)
    else:  # two sections: α²·k(1 − α)^(k−1) h/T, peaking one sample later than it starts
        np.testing.assert_allclose(
            v[1:], alpha**2 * k[1:] * (1 - alpha) ** (k[1:] - 1) * h / T, rtol=1e-9
        )
    np.testing.assert_array_equal(seen[:, 0], q[:, 0])


@backends
def test_exact_velocity_passes_the_plants(backend):
    q, v = np.array([[0.123, 0.2]]), np.array([[0.7, -0.4]])
    seen = stepped(
        sensor(backend, [0, 0], velocity="exact"), "state", "measured_state", states(q, v)
    )
    np.testing.assert_array_equal(seen[0], np.r_[q[0], v[0]])


# ---- friction ----------------------------------------------------------------------------


@backends
def test_friction_is_viscous_plus_regularized_coulomb(backend):
    b, F_c, v_s = np.array([0.01, 0.002]), np.array([0.05, 0.03]), 0.02
    config = FrictionConfig(viscous=list(b), coulomb=list(F_c), velocity_scale=v_s)
    system = build(joint_friction.declare(Setup.of(friction=config)), backend)
    context = system.CreateDefaultContext()
    for v in ([0.0, 0.0], [0.02, -0.5], [-3.0, 1e-4]):
        v = np.array(v)
        system.GetInputPort("state").FixValue(context, np.r_[0.3, -0.2, v])
        tau = system.GetOutputPort("friction_torque").Eval(context)
        np.testing.assert_allclose(tau, -(b * v + F_c * np.tanh(v / v_s)), rtol=1e-12, atol=0)
    # At |v| = v_s the Coulomb term is tanh(1) = 76 % of F_c; far beyond it, all of it.
    system.GetInputPort("state").FixValue(context, np.r_[0, 0, v_s, 100.0])
    tau = system.GetOutputPort("friction_torque").Eval(context)
    np.testing.assert_allclose(tau[0] + b[0] * v_s, -0.7616 * F_c[0], rtol=1e-4)
    np.testing.assert_allclose(tau[1] + b[1] * 100.0, -F_c[1], rtol=1e-12)


# ---- actuation ---------------------------------------------------------------------------


def sender(backend, delay, bits, u_max=(1.0, 0.5)):
    """The sampled loop's zero-order hold followed by the actuation block."""
    block = actuation.declare(
        Setup.of(
            actuation=ActuationConfig(delay_periods=delay, dac_bits=bits),
            actuator=ActuatorConfig(u_max=list(u_max), delta=[0.0, 0.0]),
            time_model=SAMPLED,
        )
    )
    builder = DiagramBuilder()
    hold = builder.AddSystem(ZeroOrderHold(T, 2))
    act = builder.AddSystem(build(block, backend))
    builder.Connect(hold.get_output_port(), act.GetInputPort("tau_held"))
    builder.ExportInput(hold.get_input_port(), "tau_cmd")
    builder.ExportOutput(act.GetOutputPort("tau_sent"), "tau_sent")
    return builder.Build()


def sent_during_each_period(system, commands: np.ndarray) -> np.ndarray:
    """τ_sent on (t_k, t_{k+1}) with the command at t_k the k-th row."""
    context = system.CreateDefaultContext()
    system.GetInputPort("tau_cmd").FixValue(context, commands[0])
    simulator = Simulator(system, context)
    simulator.Initialize()
    seen = []
    for k, value in enumerate(commands):
        system.GetInputPort("tau_cmd").FixValue(simulator.get_mutable_context(), value)
        simulator.AdvanceTo((k + 0.5) * T)
        seen.append(system.GetOutputPort("tau_sent").Eval(simulator.get_context()).copy())
    return np.array(seen)


@backends
def test_actuation_delays_by_exactly_one_period(backend):
    commands = np.column_stack([np.sin(np.arange(20.0)), np.cos(np.arange(20.0)) / 4])
    late = sent_during_each_period(sender(backend, 1, 0), commands)
    np.testing.assert_array_equal(late[0], [0.0, 0.0])  # nothing sent before t_1
    np.testing.assert_array_equal(late[1:], commands[:-1])
    now = sent_during_each_period(sender(backend, 0, 0), commands)
    np.testing.assert_array_equal(now, commands)  # d = 0: the zero-order hold itself


@backends
def test_dac_quantizes_over_plus_minus_u_max(backend):
    bits, u_max = 4, np.array([1.0, 0.5])
    step = 2 * u_max / 2**bits  # 0.125 and 0.0625 N·m
    commands = np.array([[0.3, 0.1], [-0.06, 0.03], [0.99, -0.5]])
    sent = sent_during_each_period(sender(backend, 0, bits, u_max), commands)
    np.testing.assert_allclose(sent, np.floor(commands / step + 0.5) * step, rtol=1e-15)
    np.testing.assert_allclose(sent[0], [0.25, 0.125])
    assert np.all(np.abs(sent - commands) <= step / 2 + 1e-15)


# ---- the scenarios -----------------------------------------------------------------------

ZERO = {
    "sensing.counts_per_revolution": 0,
    "sensing.velocity": "exact",
    "friction.viscous": 0,
    "friction.coulomb": 0,
    "actuation.delay_periods": 0,
    "actuation.dac_bits": 0,
}
PAIRS = {"touch_law2_hardware": "touch_law2_saturation",
         "touch_proposed_hardware": "touch_proposed_sat_fault"}  # fmt: skip


@pytest.mark.parametrize("name", PAIRS)
@backends
def test_every_magnitude_zero_reproduces_todays_touch_run(name, backend):
    runs = {}
    for scenario_name, overrides in ((name, ZERO), (PAIRS[name], {})):
        scenario = load_scenario(
            scenario_path(scenario_name),
            overrides={**overrides, "duration": 0.6, "backend": backend},
        )
        built = build_diagram(scenario)
        if overrides:  # the effects' blocks are there, at zero magnitude
            assert {"sensing", "joint_friction", "actuation", "task_error"} <= set(built.systems)
        runs[scenario_name] = run_simulation(scenario, built=built, warnings=[]).log
    a, b = runs[name], runs[PAIRS[name]]
    atol = {**golden.ATOL, **golden.SCENARIO_ATOL.get(PAIRS[name], {})}
    for signal in a:
        if signal == "V":
            np.testing.assert_allclose(a[signal], b[signal], rtol=golden.V_RTOL)
        elif signal != "t":
            np.testing.assert_allclose(a[signal], b[signal], rtol=0, atol=atol[signal])


def test_a_scenario_without_the_sections_has_none_of_the_blocks():
    built = build_diagram(load_scenario(scenario_path("touch_law2_saturation")))
    assert not {"sensing", "joint_friction", "actuation", "task_error"} & set(built.systems)


@pytest.mark.parametrize("plant_time_step", [0.0, T])
def test_hardware_scenario_backends_agree(plant_time_step):
    """The effects on, at their scenario values, on every backend (0.3 s), on the continuous
    plant and on a discrete one at the servo period. The fused backends keep the device's
    blocks apart and fuse the rest, the controller's blocks reading the measured state."""
    logs = {}
    for backend in SCENARIO_BACKENDS:
        scenario = load_scenario(
            scenario_path("touch_proposed_hardware"),
            overrides={
                "duration": 0.3,
                "backend": backend,
                "robot.plant_time_step": plant_time_step,
            },
        )
        result = run_simulation(scenario, warnings=[])
        assert result.summary["status"] == "completed", result.summary["reason"]
        logs[backend] = result.log
    for backend in SCENARIO_BACKENDS:
        for signal in ("q", "v", "e", "tau_cmd", "tau_applied", "theta_hat", "delta_hat"):
            np.testing.assert_allclose(
                logs[backend][signal],
                logs["symbolic"][signal],
                rtol=0,
                atol=golden.ATOL[signal],
                err_msg=f"{backend} {signal}",
            )
    # The log's x and e are the arm's true ones (task_error on the plant's q), not the
    # controller's, computed from the encoder's q̃: on every backend.
    arm = RobotModel(scenario.robot)
    step = 2 * math.pi / scenario.sensing.counts_per_revolution[1]
    for backend, log in logs.items():
        true_x = np.array([arm.ee_position(q) for q in log["q"]])
        np.testing.assert_allclose(log["x"], true_x, rtol=0, atol=1e-12, err_msg=backend)
        np.testing.assert_allclose(log["e"], true_x - log["x_d"], rtol=0, atol=1e-12)
        measured = np.array([arm.ee_position(np.floor(q / step + 0.5) * step) for q in log["q"]])
        assert np.abs(measured - true_x).max() > 1e-6  # the encoder's q̃ would give another x


def test_the_fused_backends_keep_the_devices_blocks_apart_and_fuse_the_rest():
    for backend in FUSED_BACKENDS:
        scenario = load_scenario(
            scenario_path("touch_proposed_hardware"), overrides={"backend": backend}
        )
        built = build_diagram(scenario)
        # the device's blocks (and the actuator behind them) as blocks of their own
        assert {"sensing", "joint_friction", "actuation", "actuator"} <= set(built.systems)
        # the controller's blocks and task_error (the log's true x and e) fused
        assert {"task_error", "controller", "regressor"} <= set(built.owners)
        assert not {"task_error", "controller", "regressor"} & set(built.systems)
        fused = built.systems["fused_controller"]
        assert {"state", "measured_state"} <= set(fused.inputs)  # the true and the measured


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"sensing.order": 3}, "sensing.order"),
        ({"sensing.velocity": "tachometer"}, "sensing.velocity"),
        ({"sensing.counts_per_revolution": [100.0]}, "sensing.counts_per_revolution"),
        ({"friction.coulomb": -1.0}, "friction.coulomb"),
        ({"friction.velocity_scale": 0.0}, "friction.velocity_scale"),
        ({"actuation.delay_periods": 2}, "actuation.delay_periods"),
        ({"time_model.kind": "continuous"}, "time_model.kind"),
        ({"actuator.u_max": math.inf}, "actuation.dac_bits"),
    ],
)
def test_bad_device_fields_are_refused_in_one_line(overrides, field):
    with pytest.raises(ScenarioError) as error:
        scenario = load_scenario(scenario_path("touch_law2_hardware"), overrides=overrides)
        build_diagram(scenario)
    message = str(error.value)
    assert message.startswith(f"{field}:") and "\n" not in message


def test_effect_sweep_figure_has_a_panel_per_effect_and_a_line_per_law():
    from satfault_drake.plotting import fig_effect_sweeps

    def row(law, value, e, status="completed", **more):
        return {"point": "0", "scenario": "s", "law": law, **more, "friction.coulomb": str(value),
                "status": status, "mean_e_tail": str(e) if e is not None else ""}  # fmt: skip

    tables = {
        "friction": [row(law, c, 1e-4 * (1 + c)) for law in ("ideal", "proposed") for c in (0, 1)],
        "actuation": [
            row("ideal", b, 1e-3, **{"actuation.delay_periods": str(d)})
            for d in (0, 1)
            for b in (0, 8)
        ]
        + [row("proposed", 0, None, "diverged", **{"actuation.delay_periods": "0"})],
    }
    for rows in tables["actuation"]:  # the axes of that sweep: the delay, then the DAC bits
        rows["actuation.dac_bits"] = rows.pop("friction.coulomb")
    fig = fig_effect_sweeps(tables, {"friction": "F_c [N·m]"})
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == ["friction", "actuation"]
    assert len(panels[0].get_lines()) == 2  # one per law
    assert len(panels[1].get_lines()) == 3  # law (2) at each delay, and the proposed law
    assert any(t.get_text() == "d" for t in panels[1].texts)  # the diverged run is marked
    assert panels[0].get_xlabel() == "F_c [N·m]"
