"""Runs that go wrong and scenarios that break the paper's assumptions (issue: robustness).

Every case ends as completed, stopped with a named status (exit 3, the log up to the stop
kept) or refused before the run (exit 2, one line, nothing written).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import satfault, scenario_path
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from satfault_drake import reference_sim
from satfault_drake.bench import DIAGRAM_MEMORY_BOUND_MB
from satfault_drake.checks import assumption_warnings, gravity_margin
from satfault_drake.diagram import build_diagram
from satfault_drake.robot import RobotModel
from satfault_drake.scenario import RobotConfig, ScenarioError, load_scenario
from satfault_drake.simulate import load_log, run_simulation
from satfault_drake.systems.desired_trajectory import desired, trajectory_arrays

FIG3 = scenario_path("fig3_proposed_sat_fault")


def _stopped_run(tmp_path, scenario, *sets):
    out = tmp_path / "run"
    args = ["run", scenario, "--out", out, "--quiet"]
    for s in sets:
        args += ["--set", s]
    proc = satfault(*args)
    return proc, out


def _check_stopped(proc, out, status):
    """Exit 3, one line naming the status and the time, the log up to the stop kept."""
    assert proc.returncode == 3, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if not line.startswith("satfault: warn")]
    assert len(lines) == 1 and lines[0].startswith(f"satfault: run {status} at t = ")
    assert "Traceback" not in proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == status
    assert 0 < summary["t_end"] < summary["duration"]
    log = load_log(out)
    assert log["t"].size > 0 and log["t"][-1] <= summary["t_end"] + 1e-12
    assert summary["t_end"] - log["t"][-1] <= summary["duration"]  # the log runs up to the stop
    return summary, log


# ---- divergence and numerical failure ----------------------------------------------------


def test_sampled_ideal_law_diverges_and_is_stopped_at_the_velocity_limit(tmp_path):
    # Law (2) without saturation commands thousands of N·m at the start; held for 1 ms that
    # is unstable, and the velocities run away within a few samples.
    proc, out = _stopped_run(
        tmp_path, scenario_path("ideal"), "time_model.kind=sampled", "limits.max_velocity=1000"
    )
    summary, log = _check_stopped(proc, out, "diverged")
    assert "limits.max_velocity" in summary["reason"]
    assert summary["t_end"] < 0.1
    # Up to the last logged sample the velocities are below the limit; the stop came right after.
    assert np.abs(log["v"]).max() <= 1000


def test_estimate_limit_stops_a_winding_up_run(tmp_path):
    proc, out = _stopped_run(
        tmp_path, scenario_path("fig1_law6_saturation"), "limits.max_estimate=50"
    )
    summary, log = _check_stopped(proc, out, "diverged")
    assert "theta_hat" in summary["reason"] and "limits.max_estimate = 50" in summary["reason"]
    assert np.abs(log["theta_hat"]).max() <= 50


def test_wall_clock_limit_stops_the_run_and_keeps_its_log(tmp_path):
    proc, out = _stopped_run(
        tmp_path, scenario_path("fig1_law6_saturation"), "limits.max_wall_time=1.0"
    )
    summary, _ = _check_stopped(proc, out, "wall_clock_limit")
    assert 1.0 <= summary["wall_s"] < 3.0
    assert "limits.max_wall_time = 1 s" in proc.stderr


def test_an_error_inside_a_block_ends_the_run_as_failed_with_the_log_kept():
    # A Python block (the symbolic ones raise nothing in C++) that fails mid-run.
    scenario = load_scenario(FIG3, overrides={"duration": 1.0, "backend": "python"})
    built = build_diagram(scenario)
    original = built.robot.reference
    calls = {"n": 0}

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 200:
            raise np.linalg.LinAlgError("Singular matrix")
        return original(*args, **kwargs)

    built.robot.reference = failing
    result = run_simulation(scenario, built=built, warnings=[])
    s = result.summary
    assert s["status"] == "failed"
    assert s["reason"].startswith("LinAlgError at t = ") and "Singular matrix" in s["reason"]
    assert 0 < s["t_end"] < 1.0
    assert result.log["t"].size > 0


def test_an_integrator_that_cannot_proceed_is_reported(tmp_path):
    # Law (6) under saturation needs steps far below 1e-3 s once Θ̂ winds up; with that as the
    # smallest step allowed (and the largest step raised above it: the scenario caps steps at
    # 1e-4 s), Drake's error-controlled integrator gives up.
    proc, out = _stopped_run(
        tmp_path,
        scenario_path("fig1_law6_saturation"),
        "simulator.max_step_size=0.01",
        "limits.min_step_size=1e-3",
    )
    summary, _ = _check_stopped(proc, out, "integrator_failure")
    assert summary["reason"].startswith("the integrator could not proceed: ")


# ---- singular configurations -------------------------------------------------------------


@pytest.mark.parametrize("q", [[0.3, 0.0], [-1.0, 1e-4], [0.5, math.pi]])
def test_a_start_at_a_singular_configuration_is_refused(tmp_path, q):
    out = tmp_path / "run"
    proc = satfault("run", FIG3, "--set", f"initial.q={q}", "--out", out)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1
    assert proc.stderr.startswith("satfault: error: initial.q: ")
    assert "singular" in proc.stderr and str(q) in proc.stderr
    assert not out.exists()


def test_the_paper_start_is_far_from_singular(robot):
    scenario = load_scenario(FIG3)
    q0 = np.asarray(scenario.initial.q)
    # det J = l1 l2 sin q2 (the two-link arm): cond J is finite and small at q2 = 1.5.
    assert abs(np.linalg.det(robot.jacobian(q0))) == pytest.approx(
        reference_sim.L1 * reference_sim.L2 * abs(math.sin(q0[1])), rel=1e-12
    )
    assert robot.jacobian_condition(q0) == pytest.approx(np.linalg.cond(robot.jacobian(q0)))
    assert robot.jacobian_condition(q0) < 3


def test_passing_near_a_singularity_stops_the_run_as_singular(tmp_path):
    # The desired path leaves the arm's reach (l1 + l2 = 2.9 m): the arm stretches out, q2 -> 0.
    proc, out = _stopped_run(
        tmp_path,
        FIG3,
        "trajectory.center=[2.6, 1.0]",
        "duration=10",
        "limits.max_jacobian_condition=20",
    )
    assert "out of reach" in proc.stderr  # the pre-run check saw it coming
    summary, log = _check_stopped(proc, out, "singular")
    assert "singular configuration q = [" in summary["reason"]
    assert "cond J = " in summary["reason"]
    # An independent look at the stop: at the last logged sample the arm is nearly stretched.
    q_last = log["q"][-1]
    assert np.linalg.cond(reference_sim.jacobian(q_last)) > 10


def test_damped_least_squares_carries_the_run_through_the_singularity(tmp_path):
    proc, out = _stopped_run(
        tmp_path,
        FIG3,
        "trajectory.center=[2.6, 1.0]",
        "duration=3",
        "limits.max_jacobian_condition=20",
        "controller.damping=0.05",
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["max_jacobian_condition"] > 20  # it went where the undamped run stopped


def test_damped_reference_acceleration_is_the_derivative_of_the_damped_reference(robot):
    # q̈r (exact) must be d/dt q̇r along a motion, with the damped J⁺ as with the plain one.
    rng = np.random.default_rng(3)
    traj = trajectory_arrays(load_scenario(FIG3).trajectory)
    lam = np.array([20.0, 20.0])
    for damping in (0.0, 0.05, 0.5):
        q0, v, a = rng.normal(size=2) + [0, 1.2], rng.normal(size=2), rng.normal(size=2)
        t0, h = 1.3, 1e-6

        def qr_dot(dt, q0=q0, v=v, a=a, damping=damping, t0=t0):
            q, qd = q0 + v * dt + 0.5 * a * dt**2, v + a * dt
            x, xd, xdd = desired(t0 + dt, *traj)
            return robot.reference(q, qd, x, xd, xdd, lam, True, damping)

        numeric = (qr_dot(h)["qr_dot"] - qr_dot(-h)["qr_dot"]) / (2 * h)
        exact = qr_dot(0.0)["qr_ddot"]  # q̇r depends on (q, t) only, so q̈ = a does not enter
        np.testing.assert_allclose(exact, numeric, rtol=1e-6, atol=1e-6)


def test_damping_changes_the_reference_only_near_a_singularity(robot):
    x, xd, xdd = desired(0.0, *trajectory_arrays(load_scenario(FIG3).trajectory))
    lam = np.array([20.0, 20.0])
    q, v = np.array([-0.15, 1.5]), np.zeros(2)
    plain = robot.reference(q, v, x, xd, xdd, lam, True, 0.0)["qr_dot"]
    damped = robot.reference(q, v, x, xd, xdd, lam, True, 1e-4)["qr_dot"]
    np.testing.assert_allclose(damped, plain, rtol=1e-6)
    q_sing = np.array([-0.15, 1e-7])
    damped_sing = robot.reference(q_sing, v, x, xd, xdd, lam, True, 0.05)["qr_dot"]
    plain_sing = robot.reference(q_sing, v, x, xd, xdd, lam, True, 0.0)["qr_dot"]
    assert np.linalg.norm(damped_sing) < 1e3 < np.linalg.norm(plain_sing)


# ---- the paper's assumptions ---------------------------------------------------------------


def _closed_form_ik(x, elbow_sign):
    l1, l2 = reference_sim.L1, reference_sim.L2
    c2 = (x[0] ** 2 + x[1] ** 2 - l1**2 - l2**2) / (2 * l1 * l2)
    q2 = elbow_sign * math.acos(c2)
    q1 = math.atan2(x[1], x[0]) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    return np.array([q1, q2])


def test_gravity_margin_along_the_desired_path_matches_closed_form_kinematics():
    scenario = load_scenario(FIG3)
    traj = trajectory_arrays(scenario.trajectory)
    times = np.linspace(0, scenario.duration, 601)
    g = np.array(
        [np.abs(reference_sim.gravity(_closed_form_ik(desired(t, *traj)[0], +1))) for t in times]
    )
    expected = np.asarray(scenario.actuator.u_max) - g.max(axis=0)
    np.testing.assert_allclose(gravity_margin(scenario), expected, rtol=1e-9)
    assert assumption_warnings(scenario) == []  # the paper's run meets Assumption 2


def test_assumption_2_is_warned_naming_the_joint_and_margin(tmp_path):
    out = tmp_path / "run"
    proc = satfault(
        "run", FIG3, "--set", "actuator.u_max=[25.0, 0.5]", "--set", "duration=0.2",
        "--out", out, "--quiet",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    overrides = {"actuator.u_max": [25.0, 0.5], "duration": 0.2}
    margin = gravity_margin(load_scenario(FIG3, overrides=overrides))
    assert margin[0] > 0 > margin[1]
    (line,) = [x for x in proc.stderr.splitlines() if "Assumption 2" in x]
    assert line.startswith("satfault: warning: Assumption 2")
    assert "joint 2" in line and f"margin {margin[1]:.3g} N·m" in line
    summary = json.loads((out / "summary.json").read_text())
    assert any("Assumption 2" in w and "joint 2" in w for w in summary["warnings"])


def test_an_unreachable_path_is_warned_before_the_run():
    scenario = load_scenario(FIG3, overrides={"trajectory.center": [3.0, 1.0]})
    (warning,) = assumption_warnings(scenario)
    assert warning.startswith("trajectory: the desired path is out of reach at t = 0 s")


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("actuator.delta", [0.2, 1.0], "each in [0, 1)"),
        ("actuator.delta", [-0.01, 0.0], "each in [0, 1)"),
        ("controller.damping", -0.1, "must be finite and >= 0"),
        ("limits.max_velocity", 0.0, "must be > 0"),
        ("limits.max_wall_time", -1.0, "must be > 0"),
        ("log_period", 1e-9, "samples over 30.0 s; at most 1e+07"),
    ],
)
def test_out_of_range_values_are_refused_naming_the_field(field, value, message):
    with pytest.raises(ScenarioError) as info:
        load_scenario(FIG3, overrides={field: value})
    text = str(info.value)
    assert text.startswith(f"{field}: ") and message in text and "\n" not in text


def test_inverse_kinematics_reports_an_unreachable_point():
    robot = RobotModel(RobotConfig())
    q, residual = robot.inverse_kinematics(np.array([3.5, 0.0]), np.array([0.0, 1.0]))
    # Out of reach: Newton's steps stall near the stretched-out arm, about 3.5 - 2.9 m away.
    assert residual == pytest.approx(3.5 - reference_sim.L1 - reference_sim.L2, abs=1e-2)
    q, residual = robot.inverse_kinematics(np.array([1.2, 1.3]), np.array([0.0, 1.0]))
    assert residual < 1e-10
    np.testing.assert_allclose(reference_sim.forward_kinematics(q), [1.2, 1.3], atol=1e-10)


# ---- memory ---------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["symbolic", "python", "compiled"])
def test_two_hundred_diagrams_in_one_process_stay_within_the_stated_memory_bound(backend):
    # In a fresh process, so that nothing else the suite allocates is counted. Each diagram is
    # built, initialized and run for 0.1 ms (a dozen integrator steps): what a diagram keeps
    # does not depend on how long it ran, and the python blocks' stiff start takes about 0.5 s
    # of CPU per 10 ms.
    code = (
        "import json; from satfault_drake.bench import memory_growth; "
        f"print(json.dumps(memory_growth({str(FIG3)!r}, count=200, duration=1e-4, "
        f"backend={backend!r})))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["count"] == 200 and result["backend"] == backend
    # Drake keeps every diagram holding Python systems (bench.py says why): with the python
    # backend the growth is linear, and each diagram costs at most the stated bound.
    bound = DIAGRAM_MEMORY_BOUND_MB[backend]
    assert result["per_diagram_mb"] <= bound, result
    steps = np.diff(result["samples_mb"])
    assert steps.max() <= 20 * bound, result  # no sudden jump in any 20 runs


@pytest.mark.parametrize("backend", ["symbolic", "python"])
def test_the_estimate_limit_holds_in_the_sampled_model_with_either_backend(tmp_path, backend):
    proc, out = _stopped_run(
        tmp_path,
        scenario_path("fig1_law6_saturation"),
        "time_model.kind=sampled",
        "limits.max_estimate=50",
        f"backend={backend}",
    )
    summary, log = _check_stopped(proc, out, "diverged")
    assert "theta_hat" in summary["reason"]
    # stopped at the first full check after the crossing: within one log period of it, so
    # at most the log's last sample is above the bound
    above = np.flatnonzero(np.abs(log["theta_hat"]).max(axis=1) > 50)
    assert above.size == 0 or above[0] >= len(log["t"]) - 1
    below = log["t"][np.abs(log["theta_hat"]).max(axis=1) <= 50]
    assert summary["t_end"] - below[-1] <= 0.01 + 1e-9  # the scenario's log period


def test_an_early_fault_onset_adds_one_discrete_update_not_one_per_onset_period():
    scenario = load_scenario(FIG3, overrides={"duration": 0.5, "actuator.fault_onset": 0.001})
    result = run_simulation(scenario, warnings=[])
    assert result.summary["status"] == "completed"
    assert result.summary["stats"]["num_discrete_updates"] == 1  # the flag, at t = onset


# The run guard within a log period: a monitor after each step (the symbolic and python
# backends, a sampled loop on a continuous plant) or the compiled loop's own call, every
# TICK_EVALUATIONS evaluations (no monitor).


class _RecordingSimulator(Simulator):
    monitors: list = []  # the monitors set, by every instance

    def set_monitor(self, monitor):
        _RecordingSimulator.monitors.append(monitor)
        super().set_monitor(monitor)


@pytest.mark.parametrize("backend", ["symbolic", "compiled"])
def test_a_stiff_run_is_stalled_within_a_log_period_with_or_without_a_monitor(monkeypatch, backend):
    import importlib

    simulate = importlib.import_module("satfault_drake.simulate")  # (the package's function)
    _RecordingSimulator.monitors = []
    monkeypatch.setattr(simulate, "Simulator", _RecordingSimulator)
    over = {"backend": backend, "duration": 2.0, "log_period": 2.0}  # one period: 2 s
    over |= {"controller.gains.K_s": [1e6, 1e6], "limits.stall_steps": 2000}
    result = run_simulation(load_scenario(FIG3, overrides=over), warnings=[])
    assert result.summary["status"] == "stalled", result.summary["reason"]
    assert result.summary["t_end"] < 0.1
    steps = result.summary["stats"]["num_integrator_steps"]
    assert 2000 <= steps <= 2 * 2000 + simulate.TICK_EVALUATIONS  # within two windows
    assert len(_RecordingSimulator.monitors) == (backend != "compiled")


@pytest.mark.parametrize("backend", ["symbolic", "compiled"])
def test_the_wall_clock_is_watched_within_a_log_period(backend):
    over = {"backend": backend, "duration": 30.0, "log_period": 30.0}  # one period: 30 s
    over |= {"limits.max_wall_time": 0.3}
    result = run_simulation(load_scenario(FIG3, overrides=over), warnings=[])
    assert result.summary["status"] == "wall_clock_limit"
    assert 0 < result.summary["t_end"] < 30.0
    assert result.summary["wall_s"] < 5.0


@pytest.mark.parametrize("backend", ["symbolic", "compiled"])
def test_steps_below_the_floor_with_longer_ones_between_are_not_a_stall(backend):
    # The ideal law's first 0.05 s: about 5 100 steps averaging below 1e-5 s (torques of
    # 1e3 N·m), some longer than 1e-5 s; a stall is a run of stall_steps, each shorter.
    over = {"backend": backend, "duration": 0.3}
    result = run_simulation(load_scenario(scenario_path("ideal"), overrides=over), warnings=[])
    assert result.summary["status"] == "completed", result.summary["reason"]
    assert result.summary["stats"]["num_integrator_steps"] > 5000  # windows were closed


def test_the_runs_integrator_statistics_are_the_whole_runs_across_the_guards_windows():
    # The guard resets the integrator's statistics at each stall window's end (its largest
    # step is the window's); the summary adds them up: the same as a bare simulation's.
    scenario = load_scenario(
        scenario_path("fig1_law6_saturation"), overrides={"backend": "compiled", "duration": 1}
    )
    built = build_diagram(scenario)
    stats = run_simulation(scenario, built=built, warnings=[]).summary["stats"]
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    plant_context = built.plant.GetMyMutableContextFromRoot(context)
    built.plant.SetPositions(plant_context, np.asarray(scenario.initial.q))
    built.plant.SetVelocities(plant_context, np.asarray(scenario.initial.v))
    simulator.AdvanceTo(scenario.duration)  # no guard (its tick was taken off the loop)
    integrator = simulator.get_integrator()
    assert stats["num_integrator_steps"] > 2 * scenario.limits.stall_steps  # two windows
    assert stats["num_integrator_steps"] == integrator.get_num_steps_taken()
    assert stats["num_derivative_evaluations"] == integrator.get_num_derivative_evaluations()
    assert stats["num_step_shrinkages_from_error_control"] == (
        integrator.get_num_step_shrinkages_from_error_control()
    )
    assert stats["largest_step_size"] == integrator.get_largest_step_size_taken()
    assert stats["smallest_adapted_step_size"] == (
        integrator.get_smallest_adapted_step_size_taken()
    )
