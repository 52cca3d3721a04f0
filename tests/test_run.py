"""`satfault run` end to end, the Python API, the resolved scenario, and refusals of bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import satfault, scenario_path

from satfault_drake import build_diagram, load_log, load_scenario, simulate
from satfault_drake.cli import main
from satfault_drake.diagram import LOG_SIGNALS
from satfault_drake.laws import condition_warnings
from satfault_drake.scenario import ScenarioError

SHORT = ["--set", "duration=0.5"]
FIG3 = scenario_path("fig3_proposed_sat_fault")


def test_run_writes_the_log_format(tmp_path):
    out = tmp_path / "run"
    result = satfault("run", scenario_path("fig3_proposed_sat_fault"), "--out", out, *SHORT)
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["log.npz", "scenario.yaml", "summary.json"]
    log = load_log(out)
    assert set(log) == {"t", *LOG_SIGNALS}
    N = 51
    np.testing.assert_allclose(log["t"], np.arange(N) * 0.01, atol=1e-12)
    shapes = dict(
        q=2, v=2, x=2, x_d=2, e=2, s=2, tau_cmd=2, tau_applied=2, xi=2, theta_hat=4, delta_hat=2
    )
    for name, width in shapes.items():
        assert log[name].shape == (N, width), name
        assert log[name].dtype == np.float64
    assert log["V"].shape == (N,)
    np.testing.assert_allclose(log["q"][0], [-0.15, 1.5])
    np.testing.assert_allclose(log["theta_hat"][0], [2, 1, 1, 1])
    np.testing.assert_allclose(log["e"], log["x"] - log["x_d"], atol=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["t_end"] == 0.5
    assert summary["wall_s"] > 0 and summary["build_s"] > 0
    assert summary["stats"]["num_derivative_evaluations"] > 0
    assert summary["metrics"]["max_abs_tau_applied"] == pytest.approx([25.0, 25.0])


def test_resolved_scenario_reruns_the_same_run(tmp_path):
    first, second = tmp_path / "a", tmp_path / "b"
    args = [*SHORT, "--set", "actuator.u_max=[20, 22]", "--set", "controller.gains.K_s=[6,6]"]
    assert (
        satfault("run", scenario_path("fig3_proposed_sat_fault"), "--out", first, *args).returncode
        == 0
    )
    resolved = load_scenario(first / "scenario.yaml")
    assert resolved.actuator.u_max == [20.0, 22.0]
    assert resolved.controller.gains.K_s == [6.0, 6.0]
    assert resolved.duration == 0.5
    assert satfault("run", first / "scenario.yaml", "--out", second).returncode == 0
    a, b = load_log(first), load_log(second)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_out_folder_is_never_overwritten_silently(tmp_path):
    # Fig. 3 rather than the ideal law: the checks are on the folder, and the ideal run's
    # first half second is stiff (2 s of CPU against 0.3 s).
    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    result = satfault("run", FIG3, "--out", out, *SHORT)
    assert result.returncode == 2
    assert "--force" in result.stderr and "Traceback" not in result.stderr
    assert (out / "notes.txt").read_text() == "mine"
    # --force replaces only a previous run folder (issue 15): a user's notes are not one.
    forced = satfault("run", FIG3, "--out", out, "--force", *SHORT)
    assert forced.returncode == 2 and "not a previous output" in forced.stderr
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    (out / "notes.txt").unlink()
    assert satfault("run", FIG3, "--out", out, *SHORT).returncode == 0
    assert satfault("run", FIG3, "--out", out, "--force", *SHORT).returncode == 0
    assert (out / "log.npz").is_file()


def test_default_output_is_a_fresh_timestamped_folder(tmp_path):
    for _ in range(2):
        assert main(["run", str(FIG3), "--quiet", *SHORT]) == 0
    made = sorted((Path.cwd() / "runs").glob("*-fig3_proposed_sat_fault*"))
    assert len(made) == 2
    assert all((run / "log.npz").is_file() for run in made)


@pytest.fixture(autouse=True)
def _chdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


GOOD = scenario_path("fig3_proposed_sat_fault").read_text()

BAD_CASES = {
    "unknown key": (
        GOOD.replace("  K_delta: 100.0", "  K_delta: 100.0\n    K_zeta: 1.0"),
        "controller.gains.K_zeta: unknown field",
    ),
    "wrong type": (
        GOOD.replace("duration: 30.0", "duration: long"),
        "duration: expected a number, got 'long'",
    ),
    "wrong length": (
        GOOD.replace("u_max: [25.0, 25.0]", "u_max: [25.0, 25.0, 25.0]"),
        "actuator.u_max: [25.0, 25.0, 25.0] is not allowed; expected 2 entries",
    ),
    "delta out of range": (
        GOOD.replace("delta: [0.2, 0.3]", "delta: [0.2, 1.0]"),
        "actuator.delta: [0.2, 1.0] is not allowed; each in [0, 1)",
    ),
    "negative delta": (GOOD.replace("delta: [0.2, 0.3]", "delta: [-0.1, 0.3]"), "actuator.delta"),
    "u_max zero": (
        GOOD.replace("u_max: [25.0, 25.0]", "u_max: [0.0, 25.0]"),
        "actuator.u_max: [0.0, 25.0] is not allowed; every limit must be > 0",
    ),
    "negative gain": (
        GOOD.replace("K_s: [5.0, 5.0]", "K_s: [5.0, -5.0]"),
        "controller.gains.K_s: [5.0, -5.0] is not allowed",
    ),
    "zero gain": (GOOD.replace("lam: [20.0, 20.0]", "lam: [0.0, 20.0]"), "controller.gains.lam"),
    "missing urdf": (
        GOOD.replace("package://satfault_drake/models/two_link.urdf", "nope.urdf"),
        "robot.urdf: ",
    ),
    "empty file": ("", "the file is empty"),
    "not yaml": ("robot: [unclosed\n  - : :", "not a YAML file"),
    "not a mapping": ("- 1\n- 2\n", "expected a mapping"),
    "log period zero": (GOOD.replace("log_period: 0.01", "log_period: 0.0"), "log_period: 0.0"),
    "log period too long": (
        GOOD.replace("log_period: 0.01", "log_period: 31.0"),
        "log_period: 31.0 is not allowed; must be > 0 and <= duration",
    ),
    "unknown law": (
        GOOD.replace("law: proposed", "law: pid"),
        "controller.law: 'pid' is not allowed; allowed: ideal, aux, proposed",
    ),
    "bad frame": (
        GOOD.replace("end_effector_frame: ee", "end_effector_frame: tool0"),
        "robot.end_effector_frame",
    ),
    "unknown integrator": (
        GOOD.replace("integration_scheme: runge_kutta3", "integration_scheme: rk45"),
        "simulator.integration_scheme: 'rk45' is not allowed; allowed: bogacki_shampine3, ",
    ),
    "later start time": (  # (Drake would start the clock there: the run would be shifted)
        GOOD.replace(
            "integration_scheme: runge_kutta3",
            "integration_scheme: runge_kutta3\n  start_time: 5.0",
        ),
        "simulator.start_time: 5.0 is not allowed; must be 0 [s]",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_scenarios_are_refused_before_anything_runs(case, tmp_path):
    text, message = BAD_CASES[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    out = tmp_path / "out"
    result = satfault("run", path, "--out", out)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) <= 3
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name not in ("bad.yaml",)]
    with pytest.raises(ScenarioError, match=message.split(":")[0]):
        build_diagram(load_scenario(path))  # the robot-dependent checks run when it is built


def test_missing_scenario_file(tmp_path):
    result = satfault("run", tmp_path / "nowhere.yaml", "--out", tmp_path / "o")
    assert result.returncode == 2
    assert "no such scenario file" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "o").exists()


def test_bad_override_names_the_field(tmp_path):
    result = satfault(
        "run", scenario_path("ideal"), "--set", "actuator.delta=[0.5, 2]", "--out", tmp_path / "o"
    )
    assert result.returncode == 2
    assert "actuator.delta" in result.stderr
    result = satfault("run", scenario_path("ideal"), "--set", "nonsense", "--out", tmp_path / "o")
    assert result.returncode == 2 and "FIELD.PATH=VALUE" in result.stderr


def test_yaml_12_floats_are_numbers():
    scenario = load_scenario(scenario_path("ideal"), overrides={"simulator.accuracy": 1e-5})
    assert scenario.simulator.accuracy == 1e-5
    scenario = load_scenario(data="simulator: {accuracy: 1e-5}\nduration: 3e1\n")
    assert scenario.simulator.accuracy == 1e-5 and scenario.duration == 30.0


def test_paper_conditions_are_warnings_not_errors():
    scenario = load_scenario(
        scenario_path("fig3_proposed_sat_fault"),
        overrides={"controller.gains.K_s": [0.5, 5.0], "controller.gains.K_xi": [3.0, 0.9]},
    )
    warnings = condition_warnings(scenario)
    assert any("K_s" in w and "(20)" in w and "[0]" in w for w in warnings)
    assert any("K_xi" in w and "(21)" in w and "[1]" in w for w in warnings)
    assert condition_warnings(load_scenario(scenario_path("fig3_proposed_sat_fault"))) == []


def test_fault_onset_mid_run():
    base = load_scenario(scenario_path("fig3_proposed_sat_fault"), overrides={"duration": 2.0})
    late = load_scenario(
        scenario_path("fig3_proposed_sat_fault"),
        overrides={"duration": 2.0, "actuator.fault_onset": 1.0},
    )
    healthy = load_scenario(
        scenario_path("fig3_proposed_sat_fault"),
        overrides={"duration": 2.0, "actuator.delta": [0.0, 0.0]},
    )
    a, b, c = simulate(late).log, simulate(healthy).log, simulate(base).log
    before = a["t"] <= 1.0
    # Up to the onset the faulty run is the healthy one, exactly; after it, they part.
    for name in ("q", "v", "theta_hat", "delta_hat", "xi"):
        np.testing.assert_array_equal(a[name][before], b[name][before], err_msg=name)
    after = a["t"] > 1.05
    assert np.abs(a["q"][after] - b["q"][after]).max() > 1e-6
    np.testing.assert_allclose(
        a["tau_applied"][after],
        np.clip((1 - np.array([0.2, 0.3])) * a["tau_cmd"][after], -25, 25),
        atol=1e-9,
    )
    assert np.abs(c["q"] - a["q"]).max() > 1e-4


def test_discrete_plant_runs_and_tracks():
    sc = load_scenario(
        scenario_path("fig3_proposed_sat_fault"),
        overrides={"duration": 3.0, "robot.plant_time_step": 0.001},
    )
    result = simulate(sc)
    assert result.summary["status"] == "completed"
    cont = simulate(
        load_scenario(scenario_path("fig3_proposed_sat_fault"), overrides={"duration": 3.0})
    )
    # Same loop, plant discretized at 1 ms: the tracking error ends up alike.
    assert result.summary["metrics"]["final_e"] < 2e-3
    assert abs(result.summary["metrics"]["final_e"] - cont.summary["metrics"]["final_e"]) < 1e-3


def test_runs_are_deterministic_in_process_and_across_processes(tmp_path):
    sc = load_scenario(scenario_path("fig3_proposed_sat_fault"), overrides={"duration": 1.0})
    a, b = simulate(sc).log, simulate(sc).log
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    for k in range(2):
        assert (
            satfault(
                "run",
                scenario_path("fig3_proposed_sat_fault"),
                "--out",
                tmp_path / f"p{k}",
                "--set",
                "duration=1.0",
            ).returncode
            == 0
        )
    p0, p1 = load_log(tmp_path / "p0"), load_log(tmp_path / "p1")
    for name in a:
        np.testing.assert_array_equal(p0[name], p1[name], err_msg=name)
        np.testing.assert_array_equal(p0[name], a[name], err_msg=name)


def test_ctrl_c_leaves_a_complete_folder_or_none(tmp_path):
    import signal
    import time

    out = tmp_path / "run"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "satfault_drake.cli",
            "run",
            str(scenario_path("ideal")),
            "--set",
            "duration=600",
            "--out",
            str(out),
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(8.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 3, err
    assert "Traceback" not in err
    assert [p.name for p in tmp_path.iterdir()] in ([], ["run"])  # no temporary folder left
    if out.exists():
        assert sorted(p.name for p in out.iterdir()) == ["log.npz", "scenario.yaml", "summary.json"]
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "interrupted"
        assert 0 < summary["t_end"] < 600
        log = load_log(out)
        assert log["t"][-1] <= summary["t_end"] + 1e-12


def test_progress_bar_only_on_a_terminal(monkeypatch, capsys):
    import io

    from satfault_drake.simulate import _progress_bar

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    screen, real_stderr = Terminal(), sys.stderr
    monkeypatch.setattr(sys, "stderr", screen)
    bar = _progress_bar(30.0)
    bar.update(1.0)  # the first two seconds stay silent
    assert screen.getvalue() == ""
    bar._start -= 3.0
    bar.update(15.0)
    bar.close()
    assert "t =   15.00 / 30 s" in screen.getvalue() and "#" * 15 in screen.getvalue()
    monkeypatch.setattr(sys, "stderr", real_stderr)
    # Through the real command stderr is a pipe, not a terminal: no bar, only the result line.
    result = satfault("run", scenario_path("ideal"), "--out", "quiet_run", "--set", "duration=0.3")
    assert result.returncode == 0 and "\r" not in result.stderr and "[#" not in result.stderr
    assert "ideal: completed" in result.stdout
    quiet = satfault(
        "run", scenario_path("ideal"), "--out", "quiet2", "--quiet", "--set", "duration=0.3"
    )
    assert quiet.returncode == 0 and quiet.stderr == ""
    assert quiet.stdout == "quiet2\n"  # --quiet still says where the run went
