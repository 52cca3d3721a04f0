"""The two forms of every block compute the same closed loop.

The ``python`` backend runs each block as a Python LeafSystem, the ``symbolic`` backend (the
default) as a SymbolicVectorSystem evaluated in C++; both are generated from the block's one
declaration and equation (satfault_drake/systems/block.py, symbolic.py). Evaluated in a
different order, their results differ at rounding level, which the adaptive integrator can
turn into different step sizes, as a rerun on another platform would: the runs agree within
the golden tolerances (golden.py, ten times the integrator's own error; v in the
no-saturation run's first 0.1 s, where the torques reach 1e3 N·m, differs by 3.4e-6 rad/s,
above that error measured on the goldens' 0.1 s samples).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import BACKEND_CASES, assert_backends_agree, scenario_path

from satfault_drake.diagram import build_diagram
from satfault_drake.scenario import load_scenario

# The python backend is the slow one: the sampled fault-mid-run case is the fused tests'.
CASES = [case for case in BACKEND_CASES if case != "sampled_fault_mid_run"]


@pytest.mark.parametrize("case", CASES)
def test_python_and_symbolic_blocks_give_the_same_run(case):
    assert_backends_agree(case, ("python", "symbolic"), duration=0.8)


@pytest.mark.parametrize(
    "name, overrides",
    [
        ("fig3_proposed_sat_fault", {}),
        ("fig3_proposed_sat_fault", {"actuator.fault_onset": 0.4}),
        ("fig3_proposed_sat_fault_1khz", {}),
        ("fig1_law6_saturation", {}),
        ("touch_law2_saturation", {}),
    ],
)
def test_symbolic_blocks_have_the_python_blocks_ports(name, overrides):
    assert load_scenario(scenario_path(name)).backend == "symbolic"  # the default
    built = {
        backend: build_diagram(
            load_scenario(scenario_path(name), overrides={**overrides, "backend": backend})
        )
        for backend in ("python", "symbolic")
    }
    assert built["python"].systems.keys() == built["symbolic"].systems.keys()
    for key, system in built["python"].systems.items():
        twin = built["symbolic"].systems[key]
        assert system.get_name() == twin.get_name() == key  # one name per block
        for kind in ("input", "output"):
            count = getattr(system, f"num_{kind}_ports")()
            ports = [getattr(system, f"get_{kind}_port")(k) for k in range(count)]
            twin_count = getattr(twin, f"num_{kind}_ports")()
            twin_ports = [getattr(twin, f"get_{kind}_port")(k) for k in range(twin_count)]
            assert [(p.get_name(), p.size()) for p in twin_ports] == [
                (p.get_name(), p.size()) for p in ports
            ], (key, kind)


def test_symbolic_blocks_make_no_python_calls_per_evaluation():
    from satfault_drake.bench import count_callbacks

    python = count_callbacks(
        load_scenario(scenario_path("fig3_proposed_sat_fault"), overrides={"backend": "python"}),
        0.05,
    )
    symbolic = count_callbacks(load_scenario(scenario_path("fig3_proposed_sat_fault")), 0.05)
    assert python["callbacks_per_evaluation"] > 5
    assert symbolic["callback_run_python_callbacks"] == 0


def test_declarations_compose_into_one_expression(robot):
    """The declarations allow a fused backend (several blocks in one SymbolicVectorSystem):
    the controller's τ* expression fed into the compensation's equation is τᵖ as one
    expression of the controller's inputs and δ̂, equal to the two Python blocks chained."""
    import pydrake.symbolic as sym

    from satfault_drake.ops import SYMBOLIC, expressions
    from satfault_drake.systems import Setup, build, controller, fault_compensation

    scenario = load_scenario(scenario_path("fig3_proposed_sat_fault"))
    setup = Setup(scenario, robot)
    ctrl, comp = controller.declare(setup), fault_compensation.declare(setup)
    variables = {k: sym.MakeVectorVariable(n, k) for k, n in {**ctrl.inputs, **comp.inputs}.items()}
    u = {k: expressions(v) for k, v in variables.items()}
    with np.errstate(all="ignore"):  # Drake's symbolic arithmetic raises numpy's "invalid"
        (tau_star,) = ctrl.equation(SYMBOLIC, u, None, None)[0].values()
        fused = comp.equation(SYMBOLIC, {**u, "tau_star": tau_star}, None, None)[0]["tau_cmd"]
    rng = np.random.default_rng(3)
    values = {k: rng.normal(size=v.size) for k, v in variables.items()}
    values["delta_hat"] = np.array([0.2, 0.4])
    env = {var: x for k, v in variables.items() for var, x in zip(v, values[k], strict=True)}
    systems = [build(block, "python") for block in (ctrl, comp)]
    contexts = [s.CreateDefaultContext() for s in systems]
    for system, context in zip(systems, contexts, strict=True):
        for k in range(system.num_input_ports()):
            port = system.get_input_port(k)
            port.FixValue(context, values[port.get_name()])
    values["tau_star"] = systems[0].GetOutputPort("tau_star").Eval(contexts[0])
    systems[1].GetInputPort("tau_star").FixValue(contexts[1], values["tau_star"])
    chained = systems[1].GetOutputPort("tau_cmd").Eval(contexts[1])
    np.testing.assert_allclose([e.Evaluate(env) for e in fused], chained, rtol=1e-12)
