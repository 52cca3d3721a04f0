"""A user's law outside the package (tests/user_law/kelly_law.py) and its scenario file, run by
`satfault run` through the law's import path on every backend, and a user's extra block, stop
condition and signal lookup through the Python API."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT, satfault, scenario_path

from satfault_drake import golden
from satfault_drake.cli import main
from satfault_drake.files import read_log
from satfault_drake.scenario import ScenarioError, load_scenario
from satfault_drake.systems.compiled import compiler

FOLDER = ROOT / "tests" / "user_law"
KELLY = FOLDER / "kelly.yaml"
BACKENDS = ["symbolic", "fused", "python"] + (["compiled"] if compiler() is not None else [])
DURATION = {"python": 0.2}  # (a Python block evaluation per step)


def _run(tmp_path, backend):
    out = tmp_path / backend
    args = ["run", str(KELLY), "--quiet", "--out", str(out)]
    args += ["--set", f"backend={backend}", "--set", f"duration={DURATION.get(backend, 0.5)}"]
    assert main(args) == 0
    return read_log(out)


def test_a_users_law_runs_by_its_import_path_on_every_backend(tmp_path):
    logs = {backend: _run(tmp_path, backend) for backend in BACKENDS}
    for backend, log in logs.items():
        # its own blocks' signals in the log, beside the standard ones
        assert {"tau_pd", "theta_hat", "V", "q", "tau_applied"} <= set(log), backend
        assert np.all(np.isfinite(log["tau_pd"])) and np.any(log["tau_pd"] != 0), backend
        # its gravity estimate moves from the scenario's Θ̂(0)
        assert not np.allclose(log["theta_hat"][-1], log["theta_hat"][0]), backend
        # the law's ξ and δ̂ do not exist: logged as zeros
        assert not np.any(log["xi"]) and not np.any(log["delta_hat"]), backend
        # the actuator (3)-(4) saturates its command at ū = 25 N m
        assert np.abs(log["tau_applied"]).max() <= 25.0 + 1e-9, backend
    base = logs["symbolic"]
    for backend, log in logs.items():  # the backends agree within the goldens' tolerances
        k = len(log["t"])
        np.testing.assert_array_equal(log["t"], base["t"][:k])
        for name in ("q", "v", "e", "tau_cmd", "theta_hat"):
            np.testing.assert_allclose(
                log[name], base[name][:k], atol=golden.ATOL[name], err_msg=f"{backend} {name}"
            )
        np.testing.assert_allclose(log["tau_pd"], base["tau_pd"][:k], atol=golden.ATOL["tau_cmd"])


def test_a_law_by_import_path_from_the_command_line_process(tmp_path):
    # A new process, the law's folder not on its path: found from the scenario file's folder.
    out = tmp_path / "run"
    done = satfault("run", KELLY, "--quiet", "--out", out, "--set", "duration=0.1", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "tau_pd" in read_log(out)


def test_a_gain_the_law_does_not_read_is_one_warning(tmp_path):
    scenario = load_scenario(KELLY, overrides={"controller.gains.K_xi": [3.0, 3.0]})
    from satfault_drake.checks import pre_run_warnings

    warnings = pre_run_warnings(scenario)
    ignored = [w for w in warnings if "does not read" in w]
    assert ignored == ["controller.gains.K_xi: law kelly_law:KELLY does not read it (ignored)"]
    with pytest.raises(ScenarioError, match=r"controller\.gains\.K_typo: unknown field"):
        load_scenario(KELLY, overrides={"controller.gains.K_typo": 1.0})
    with pytest.raises(ScenarioError, match="no_such_module"):
        load_scenario(KELLY, overrides={"controller.law": "no_such_module:LAW"})
    with pytest.raises(ScenarioError, match="is nothing, not a Law"):
        load_scenario(KELLY, overrides={"controller.law": "kelly_law:NOPE"})


def test_extra_block_monitor_and_signal_lookup_on_every_backend():
    from satfault_drake import Block, build_diagram, run_simulation

    def push(setup):  # a constant external torque on the first joint, logged
        n = setup.robot.n

        def equation(ops, u, x, t):  # noqa: ANN001, ANN202
            return {"tau_push": np.r_[2.0, np.zeros(n - 1)]}, None

        return Block(
            "push", {}, {"tau_push": n}, equation, logged=("tau_push",), forces=("tau_push",)
        )

    seen = {}
    for backend in BACKENDS:
        scenario = load_scenario(
            scenario_path("fig3_proposed_sat_fault"),
            overrides={"duration": 0.3 if backend != "python" else 0.1, "backend": backend},
        )
        built = build_diagram(scenario, extra_blocks=[push])
        values = []

        def probe(built, context, values=values):
            values.append(float(built.value("V", context)[0]))
            s = built.value("s", context)
            return "s left the box" if np.abs(s).max() > 1e6 else None

        def stop_late(built, context):
            return "stopped by the test" if context.get_time() >= 0.05 else None

        result = run_simulation(scenario, built=built, monitors=[probe, stop_late])
        assert result.summary["status"] == "stopped"
        assert result.summary["reason"] == "stopped by the test"
        np.testing.assert_allclose(result.log["tau_push"][:, 0], 2.0)
        assert len(values) == 5 and all(np.isfinite(values))  # after each of 5 log periods
        np.testing.assert_allclose(values[-1], result.log["V"][-1], rtol=1e-9)
        seen[backend] = result.log
    base = seen["symbolic"]
    for backend, log in seen.items():
        np.testing.assert_allclose(log["q"], base["q"], atol=golden.ATOL["q"], err_msg=backend)
    # the push moves the arm: the same run without it differs
    scenario = load_scenario(scenario_path("fig3_proposed_sat_fault"), overrides={"duration": 0.05})
    plain = run_simulation(scenario)
    assert np.abs(plain.log["q"][-1] - base["q"][-1]).max() > 1e-6


def test_prebuild_exports_a_port_and_a_laws_gains_type_is_checked():
    from pydrake.systems.primitives import PassThrough

    from satfault_drake import build_diagram, resolve_law

    scenario = load_scenario(scenario_path("fig3_proposed_sat_fault"), overrides={"duration": 0.1})

    def prebuild(builder, systems):  # the applied torque out of the diagram, through a system
        tap = builder.AddSystem(PassThrough(2))
        tap.set_name("tap")
        builder.Connect(systems["actuator"].GetOutputPort("tau_applied"), tap.get_input_port())
        builder.ExportOutput(tap.get_output_port(), "tau_applied_out")

    built = build_diagram(scenario, prebuild=prebuild)
    port = built.diagram.GetOutputPort("tau_applied_out")
    context = built.diagram.CreateDefaultContext()
    expected = built.port("tau_applied").Eval(
        built.systems["actuator"].GetMyContextFromRoot(context)
    )
    np.testing.assert_array_equal(port.Eval(context), expected)
    assert built.law is resolve_law("proposed")
    # a law whose gains type is not the scenario's: a one-line error naming the field
    with pytest.raises(ScenarioError, match=r"controller\.gains: a GainsConfig; law ideal reads"):
        build_diagram(scenario, law=resolve_law("ideal"))
