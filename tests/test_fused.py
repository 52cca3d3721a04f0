"""The fused backend: the controller's blocks composed from their declarations into a few
SymbolicVectorSystems (satfault_drake/systems/fused.py) run the composed diagram's closed loop;
the compiled backend (the same loop compiled, tests/test_compiled.py) passes the same goldens.

Both evaluate the same expressions, grouped differently, so they agree at rounding level; the
adaptive integrator can turn that into different step sizes, so the runs are held to the golden
tolerances (golden.py), as the python and symbolic backends are (test_backends.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import BACKEND_CASES, ROOT, assert_backends_agree, scenario_path
from pydrake.systems.framework import Diagram

from satfault_drake import golden
from satfault_drake.bench import count_callbacks
from satfault_drake.diagram import build_diagram
from satfault_drake.scenario import load_scenario
from satfault_drake.simulate import run_simulation
from satfault_drake.systems.backends import BACKENDS


@pytest.mark.parametrize("case", BACKEND_CASES)
def test_fused_gives_the_composed_diagrams_log(case):
    assert_backends_agree(case, ("symbolic", "fused"), duration=0.3)


@pytest.mark.parametrize(
    "name", ["fig3_proposed_sat_fault", "fig3_proposed_sat_fault_1khz", "ideal"]
)
def test_fused_controller_is_one_system_wired_by_the_blocks_port_names(name):
    composed = build_diagram(load_scenario(scenario_path(name)))
    fused = build_diagram(load_scenario(scenario_path(name), overrides={"backend": "fused"}))
    sampled = composed.scenario.time_model.kind == "sampled"
    # the composed diagram (the default) keeps one system per block
    assert set(composed.systems) - {"zero_order_hold"} == set(composed.owners)
    # fused: one controller system (the actuator apart behind the sampled model's hold)
    apart = {"actuator", "zero_order_hold"} if sampled else set()
    assert set(fused.systems) == {"fused_controller"} | apart
    controller = fused.systems["fused_controller"]
    assert list(controller.inputs) == ["state"]  # the inputs wired by name
    # its systems are the closed loop's own (the top diagram's children), none a Diagram
    inner = set(map(id, controller.GetSystems()))
    assert inner and inner <= set(map(id, fused.diagram.GetSystems()))
    assert not any(isinstance(s, Diagram) for s in controller.GetSystems())
    assert controller.owns(controller.GetOutputPort("theta_hat"))
    assert not controller.owns(fused.plant.get_state_output_port())
    assert set(fused.owners) == set(composed.owners)
    for block, system in composed.owners.items():  # every port the run reads, same size
        twin = fused.owners[block]
        for k in range(system.num_output_ports()):
            port = system.get_output_port(k)
            if twin.HasOutputPort(port.get_name()):
                assert twin.GetOutputPort(port.get_name()).size() == port.size()
    # the loop's and the run guard's ports; every other signal comes from the readout
    for port in ("theta_hat", "tau_cmd" if sampled else "tau_applied", "fused_inputs"):
        assert controller.HasOutputPort(port)
    assert not controller.HasOutputPort("J")
    readout = dict(fused.readout.signals)
    sizes = {
        system.get_output_port(k).get_name(): system.get_output_port(k).size()
        for system in composed.owners.values()
        for k in range(system.num_output_ports())
    }
    for port in ("s", "V", "x", "e", "theta_hat"):
        assert readout[port] == sizes[port]
    assert "J" not in readout and dict(fused.jacobian.signals) == {"J": sizes["J"]}
    # logged: the controller's inputs alone (and the actuator's output when it is apart)
    assert set(fused.loggers) == {"fused_inputs"} | ({"tau_applied"} if sampled else set())
    # fewer systems for the framework to evaluate and invalidate
    assert _leaf_systems(fused.diagram) < _leaf_systems(composed.diagram)


def _leaf_systems(system) -> int:  # noqa: ANN001
    if not isinstance(system, Diagram):
        return 1
    return sum(_leaf_systems(s) for s in system.GetSystems())


def test_a_discrete_plant_at_the_period_makes_the_sampled_loop_discrete():
    """Plant at the controller's period: nothing is integrated (no constant state in the
    symbolic systems), the plant holds the command over its step (no hold before it), and
    the fused controller gives the composed diagram's log."""
    over = {"robot.plant_time_step": 0.001, "duration": 0.3}
    logs = {}
    for backend in ("symbolic", "fused"):
        scenario = load_scenario(
            scenario_path("fig3_proposed_sat_fault_1khz"), overrides={**over, "backend": backend}
        )
        built = build_diagram(scenario)
        assert built.diagram.CreateDefaultContext().num_continuous_states() == 0
        assert "zero_order_hold" not in built.systems
        result = run_simulation(scenario, built=built, warnings=[])
        assert result.summary["stats"]["num_derivative_evaluations"] == 0
        assert result.summary["status"] == "completed"
        logs[backend] = result.log
    for name in ("q", "v", "tau_cmd", "tau_applied", "theta_hat", "V"):
        np.testing.assert_allclose(logs["fused"][name], logs["symbolic"][name], rtol=1e-9,
                                   atol=1e-9, err_msg=name)  # fmt: skip
    # the command is held by the plant: tau_applied at a sample is the actuator's output of
    # the command computed from that sample's state
    np.testing.assert_allclose(
        logs["fused"]["tau_applied"],
        np.clip((1 - np.array([0.2, 0.3])) * logs["fused"]["tau_cmd"], -25, 25),
        atol=1e-9,
    )


def test_fused_makes_no_python_calls_per_evaluation():
    scenario = load_scenario(
        scenario_path("fig3_proposed_sat_fault"), overrides={"backend": "fused"}
    )
    assert count_callbacks(scenario, 0.05)["callback_run_python_callbacks"] == 0


def test_fused_run_guard_sees_a_diverging_estimate():
    """The run guard reads the estimates from the fused controller's ports."""
    scenario = load_scenario(
        scenario_path("fig3_proposed_sat_fault"),
        overrides={"backend": "fused", "duration": 0.5, "limits.max_estimate": 1.5},
    )
    result = run_simulation(scenario, warnings=[])
    assert result.summary["status"] == "diverged"
    assert "theta_hat" in result.summary["reason"]


@pytest.mark.parametrize("backend", ["symbolic", "fused", "compiled"])
def test_the_run_guard_stops_a_discrete_loop_between_its_advances(backend):
    """With nothing integrated the guard runs between advances of one log period (no
    monitor): a diverging estimate still stops the run within one log period."""
    scenario = load_scenario(
        scenario_path("fig1_law6_saturation"),
        overrides={
            "backend": backend,
            "time_model.kind": "sampled",
            "robot.plant_time_step": 0.001,
            "limits.max_estimate": 50.0,
            "duration": 3.0,
        },
    )
    result = run_simulation(scenario, warnings=[])
    assert result.summary["status"] == "diverged"
    assert "theta_hat" in result.summary["reason"]
    log = result.log
    over = np.abs(log["theta_hat"]).max(axis=1) > 50
    first = np.flatnonzero(over)[0] if over.any() else len(log["t"])
    assert first >= len(log["t"]) - 1  # at most the last sample is above the bound
    assert result.summary["t_end"] - log["t"][~over][-1] <= scenario.log_period + 1e-9
    assert 0 < result.summary["t_end"] < 3.0


# The scenarios the fused backend can run (every one): each against its golden, the paper's
# two headline runs over their whole 30 s, the others over their first 3 s, the Touch with its
# device effects (the friction: about 50 evaluations per 1 ms sample) over its first second
# (their goldens' whole length, or the compiled runs', is test_golden's).
FUSED_GOLDEN = {
    "touch_law2_hardware": 1.0,
    "touch_proposed_hardware": 1.0,
    "fig3_proposed_sat_fault": None,
    "fig3_proposed_sat_fault_1khz": None,
    "ideal": 3.0,
    "proposed_no_saturation": 3.0,
    "fig1_law6_saturation": 3.0,
    "three_link_proposed_sat_fault": 3.0,
    "touch_proposed_sat_fault": 3.0,
    "touch_law2_saturation": 3.0,
    "touch_identify_excitation": 3.0,
    "two_link_identify_excitation": 3.0,
    # The 6- and 7-joint arms (their staged Newton–Euler regressor): the start, where the
    # saturation's torques take the integrator's smallest steps (their compiled whole runs
    # are test_golden's); law (2) is chaotic: rounding-level differences grow to 1e-2 rad by
    # 0.3 s.
    "ur5e_proposed_sat_fault": 0.1,
    "iiwa14_proposed_sat_fault": 0.1,
    "iiwa14_law2_sat_fault": 0.1,
}


@pytest.mark.parametrize("backend", ["fused", "compiled"])
@pytest.mark.parametrize("name", sorted(FUSED_GOLDEN))
def test_the_fused_backend_passes_the_goldens(name, backend):
    reference = golden.load_golden(name, ROOT / "tests" / "golden")
    duration = FUSED_GOLDEN[name]
    over = {"backend": backend} | ({"duration": duration} if duration else {})
    scenario = load_scenario(scenario_path(name), overrides=over)
    log = run_simulation(scenario, warnings=[]).log
    if duration:
        stop = int(np.searchsorted(reference["t"], duration + 1e-9))
        reference = {k: v[:stop] for k, v in reference.items()}
    passed, report = golden.check_golden(name, log, reference)
    assert passed, report


@pytest.mark.parametrize("backend", ["fused", "compiled"])
def test_every_scenario_the_fused_backend_can_run_is_in_its_golden_test(backend):
    from satfault_drake.scenario import ScenarioError

    runnable = set()
    for name in golden.scenario_names(ROOT / "diagrams"):
        try:
            build_diagram(load_scenario(scenario_path(name), overrides={"backend": backend}))
        except ScenarioError:
            continue
        runnable.add(name)
    assert runnable == set(FUSED_GOLDEN)


@pytest.mark.parametrize("backend", ["symbolic", "fused", "compiled"])
def test_a_regressor_without_a_symbolic_form_is_refused_on_the_cpp_backends(backend):
    """Every regressor of the package has a symbolic form (the Newton–Euler one its staged
    recursion); one that has none (``symbolic = False``) runs on the python backend only."""
    from satfault_drake.robot import Regressor, RobotModel
    from satfault_drake.scenario import ScenarioError

    robot = RobotModel(load_scenario(scenario_path("fig3_proposed_sat_fault")).robot)

    class Numeric(Regressor):
        symbolic = False

    robot.regressor = Numeric()
    robot.check_backend(BACKENDS["python"])
    with pytest.raises(ScenarioError) as error:
        robot.check_backend(BACKENDS[backend])
    assert str(error.value) == (
        f"backend: {backend!r} is not allowed for this arm (n = 2 joints); its regressor is "
        "numeric: use backend: python"
    )
