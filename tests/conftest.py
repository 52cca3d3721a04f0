"""Shared fixtures: the scenario files, the robot model, and the paper's 30 s runs.

The paper runs are expensive (the law-(6) run is stiff under saturation and takes minutes), so
each is computed once per test session and shared between pytest-xdist workers through a folder
of the session: the first worker that needs a run computes it under a file lock and writes it
with the same code as ``satfault run``; the others read it. The tests that need the law-(6) run
are collected first, as one xdist group, so one worker starts on it at once while the other runs
the rest of the suite, the slowest tests first.
"""

from __future__ import annotations

import fcntl
import functools
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from satfault_drake.robot import RobotModel
from satfault_drake.scenario import RobotConfig, load_scenario
from satfault_drake.systems.compiled import compiler

ROOT = Path(__file__).resolve().parents[1]
DIAGRAMS = ROOT / "diagrams"
SLOWEST_RUN = "fig1_law6_saturation"
_SHARED: Path | None = None


def satfault(*args, cwd=None, env=None) -> subprocess.CompletedProcess:
    """The real `satfault` command, run as a subprocess with its output captured."""
    return subprocess.run(
        [sys.executable, "-m", "satfault_drake.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
    )


def handler_installed(pid: int, signum: int) -> bool:
    """Whether process ``pid`` has a handler for ``signum`` (it has started its run)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (signum - 1) & 1)
    return False


def assert_one_line_error(stderr: str, *needles: str) -> None:
    """A bad-input message: one line, `satfault: error: ...`, no traceback, with each needle."""
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("satfault: error: "), stderr
    assert "Traceback" not in stderr
    for needle in needles:
        assert needle in lines[0], (needle, stderr)


def assert_regressor_is_inverse_dynamics(robot: RobotModel, states) -> None:
    """YΘ with q̇r = q̇ equals the model plant's own inverse dynamics (gravity included)."""
    import numpy as np
    from pydrake.multibody.tree import MultibodyForces

    plant = robot.plant
    context, forces = plant.CreateDefaultContext(), MultibodyForces(plant)
    for q, v, a in states:
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        forces.SetZero()
        plant.CalcForceElementsContribution(context, forces)
        tau = plant.CalcInverseDynamics(context, a, forces)
        np.testing.assert_allclose(
            robot.Y(q, v, v, a) @ robot.theta_true,
            tau,
            rtol=0,
            atol=1e-9 * (np.abs(tau).max() + 1e-3),
        )


def scenario_path(name: str) -> Path:
    return DIAGRAMS / f"{name}.yaml"


class _StoredRun:
    def __init__(self, log: dict, summary: dict) -> None:
        self.log = log
        self.summary = summary


# The scenario runs the suite computes with the compiled backend, where a C compiler is found:
# those whose claims are the scenario's, not a backend's. The paper's own continuous runs
# (ideal, proposed_no_saturation, fig3_proposed_sat_fault) stay on the default (symbolic)
# backend over their whole 30 s. On the default backend and compiled: the law-(6) run (about
# 950 000 evaluations, stiff once Θ̂ has wound up) about 105 s and 25 s; the Touch's 30 s runs
# about 15 s and 3.6 s; its 15 s device runs about 85 s and 24 s. The compiled loop is held to
# the default backend's log by tests/test_fused.py, tests/test_compiled.py and
# tests/test_hardware.py, and to the goldens by both; tests/test_golden.py checks each of these
# runs against its golden and the default backend's first seconds as well, and
# `satfault golden NAME` checks the default backend's whole run.
COMPILED_RUNS = (
    SLOWEST_RUN,
    "fig3_proposed_sat_fault_1khz",
    "three_link_proposed_sat_fault",
    "touch_identify_excitation",
    "touch_law2_hardware",
    "touch_law2_saturation",
    "touch_proposed_hardware",
    "touch_proposed_sat_fault",
    "two_link_identify_excitation",
    # the 6- and 7-joint arms (their staged Newton–Euler regressor)
    "ur5e_proposed_sat_fault",
    "iiwa14_proposed_sat_fault",
)
# The overrides of those runs, and of the suite's other long runs of a scenario
# (tests/test_mass_scale.py): the compiled backend, or none without a C compiler.
LONG_RUN_OVERRIDES = {"backend": "compiled"} if compiler() is not None else {}
PAPER_RUN_BACKEND = (
    {name: LONG_RUN_OVERRIDES["backend"] for name in COMPILED_RUNS} if LONG_RUN_OVERRIDES else {}
)


@functools.cache
def paper_run(name: str) -> _StoredRun:
    """The Drake run of a paper scenario, computed once per test session (across workers),
    with the default backend or that of PAPER_RUN_BACKEND."""
    import json

    from satfault_drake.simulate import load_log, run_simulation, write_run

    assert _SHARED is not None
    out = _SHARED / name
    over = {"backend": PAPER_RUN_BACKEND[name]} if name in PAPER_RUN_BACKEND else {}
    with open(_SHARED / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / "summary.json").is_file():
            write_run(run_simulation(load_scenario(scenario_path(name), overrides=over)), out)
    return _StoredRun(load_log(out), json.loads((out / "summary.json").read_text()))


@functools.cache
def reference_run(name: str):
    """The numpy/scipy reference run of a paper scenario, at tight tolerances."""
    from satfault_drake.reference_sim import simulate_reference

    return simulate_reference(
        load_scenario(scenario_path(name)), method="DOP853", rtol=1e-10, atol=1e-12
    )


@pytest.fixture(scope="session", autouse=True)
def _shared_runs(tmp_path_factory, worker_id):
    global _SHARED
    base = tmp_path_factory.getbasetemp()
    if worker_id != "master":
        base = base.parent  # shared by all workers of this session
    _SHARED = base / "paper_runs"
    _SHARED.mkdir(parents=True, exist_ok=True)
    # The regressors derived from URDFs are cached in the session's folder, not the user's.
    os.environ["SATFAULT_CACHE_DIR"] = str(base / "regressor_cache")
    yield


# The tests that read the law-(6) paper run (the suite's longest item): one xdist group, so one
# worker computes the run and then the tests that need it, rather than the others waiting on
# its lock.
LAW6_RUN_TESTS = (
    "test_run_matches_its_golden[fig1_law6_saturation]",
    "test_law6_under_saturation_loses_tracking_and_winds_up",
    "test_proposed_tracks_like_the_ideal_case_unlike_law6",
)
# The slowest other tests (CPU seconds on a 2-core machine, measured with the suite), started
# first, longest first, so that no long test starts last and holds one worker while the other
# idles. Unlisted tests follow in collection order; xdist's loadgroup sends the groups (the
# law-(6) run's, the wheel's) out before single tests.
SLOW_FIRST = (
    "test_every_command_of_the_readme_and_the_docs_runs_shortened[performance.md]",
    "test_every_command_of_the_readme_and_the_docs_runs_shortened[README.md]",
    "test_every_command_of_the_readme_and_the_docs_runs_shortened[sweeps.md]",
    "test_help_examples.py::test_the_examples_of_a_help_run[bench]",
    "test_packaging.py::test_the_readme_commands_work_from_a_wheel_outside_the_checkout",
    "test_help_examples.py::test_the_examples_of_a_help_run[golden]",
    "test_help_examples.py::test_the_examples_of_a_help_run[sweep]",
    "test_two_hundred_diagrams_in_one_process_stay_within_the_stated_memory_bound[python]",
    "test_notebooks.py::test_04_touch_experiment",
    "test_golden.py::test_run_matches_its_golden[touch_proposed_hardware]",
    "test_fuzz.py::test_any_generated_scenario_ends_cleanly",
    "test_golden.py::test_run_matches_its_golden[ur5e_proposed_sat_fault]",
    "test_python_and_symbolic_blocks_give_the_same_run[no_saturation]",
    "test_golden.py::test_run_matches_its_golden[touch_law2_hardware]",
    "test_two_hundred_diagrams_in_one_process_stay_within_the_stated_memory_bound[symbolic]",
    "test_python_and_symbolic_blocks_give_the_same_run[law6]",
    "test_python_and_symbolic_blocks_give_the_same_run[ideal]",
    "test_drake_matches_reference_over_30s[proposed_no_saturation]",
    "test_two_hundred_diagrams_in_one_process_stay_within_the_stated_memory_bound[compiled]",
    "test_notebooks.py::test_02_paper_section4_prints_the_claims_table",
    "test_golden.py::test_run_matches_its_golden[iiwa14_proposed_sat_fault]",
    "test_chromium_draws_the_arm_and_it_moves",
    "test_a_looser_scipy_rung_is_less_accurate_than_drake",
    "test_swapping_the_regressor_keeps_the_closed_loop_with_theta_hat_mapped",
    "test_notebooks.py::test_01_composed_loop_runs_alike_on_every_backend",
    "test_law_2_chatters_on_a_quarter_of_the_touchs_masses",
    "test_notebooks.py::test_03_fault_mid_run",
    "test_golden.py::test_run_matches_its_golden[three_link_proposed_sat_fault]",
    "test_progress_bar_only_on_a_terminal",
    "test_golden.py::test_run_matches_its_golden[touch_identify_excitation]",
    "test_a_killed_sweep_continues_where_it_stopped",
    "test_the_20_point_study_resumes_after_a_kill_and_gives_the_same_classes_on_dask",
    "test_ctrl_c_leaves_a_complete_folder_or_none",
)


def pytest_collection_modifyitems(config, items):
    def rank(item):
        if item.name in LAW6_RUN_TESTS:
            return -1
        for k, needle in enumerate(SLOW_FIRST):
            if item.nodeid.endswith(needle):
                return k
        return len(SLOW_FIRST)

    for item in items:
        if item.name in LAW6_RUN_TESTS:
            item.add_marker(pytest.mark.xdist_group(SLOWEST_RUN))
    items.sort(key=rank)  # stable: the law-(6) golden stays first in its group


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    return RobotModel(RobotConfig())


# Scenario variants every backend must run alike: (scenario name, overrides).
BACKEND_CASES = {
    "ideal": ("ideal", {}),
    "law6": ("fig1_law6_saturation", {}),
    "proposed": ("fig3_proposed_sat_fault", {}),
    "no_saturation": ("proposed_no_saturation", {}),
    "sampled_1khz": ("fig3_proposed_sat_fault_1khz", {}),
    "fault_mid_run": ("fig3_proposed_sat_fault", {"actuator.fault_onset": 0.4}),
    "sampled_fault_mid_run": ("fig3_proposed_sat_fault_1khz", {"actuator.fault_onset": 0.4}),
    "tanh_paper_qr": (
        "fig3_proposed_sat_fault",
        {"controller.sign_function": "tanh", "controller.qr_ddot": "paper"},
    ),
    "damped": ("fig3_proposed_sat_fault", {"controller.damping": 0.05}),
}


def assert_backends_agree(case: str, backends: tuple[str, str], duration: float) -> None:
    """The case's run on both backends: the same samples, each signal within its golden
    tolerance (satfault_drake/golden.py), V within its relative tolerance."""
    from satfault_drake import golden
    from satfault_drake.simulate import run_simulation

    name, overrides = BACKEND_CASES[case]
    # The python blocks' stiff starts (the torques near 1e3 N·m) take minutes of wall time on a
    # loaded machine: past the default cap of 60 s plus 60 s per simulated second, the run
    # would stop as wall_clock_limit. Its budget here is a generous fixed one.
    limits = {"limits.max_wall_time": 1800.0}
    logs = []
    for backend in backends:
        scenario = load_scenario(
            scenario_path(name),
            overrides={**overrides, **limits, "duration": duration, "backend": backend},
        )
        result = run_simulation(scenario, warnings=[])
        assert result.summary["status"] == "completed"
        logs.append(result.log)
    a, b = logs
    assert a.keys() == b.keys()
    atol = {**golden.ATOL, **golden.SCENARIO_ATOL.get(name, {})}
    for signal in a:
        assert b[signal].shape == a[signal].shape, signal
        if signal == "V":
            np.testing.assert_allclose(b[signal], a[signal], rtol=golden.V_RTOL)
        elif signal == "t":
            np.testing.assert_array_equal(b[signal], a[signal])
        else:
            np.testing.assert_allclose(
                b[signal], a[signal], rtol=0, atol=atol[signal], err_msg=signal
            )


class _Progress:
    """A progress line with an estimate of the time left, every PERIOD_S on the controller.

    The estimate is what is left of the last measured whole run's time, then, past it, linear
    in the tests done.
    """

    PERIOD_S = 30.0

    def __init__(self, config) -> None:
        self.config = config
        self.total = 0
        self.done = 0
        self.start = time.monotonic()
        self.last = self.start
        try:  # the last measured whole run: its time, and how many tests it ran
            prior = json.loads((ROOT / "docs/bench/suite.json").read_text())
            self.prior_s, self.prior_tests = float(prior["wall_s"]), int(prior["tests"])
        except (OSError, ValueError, KeyError, TypeError):
            self.prior_s, self.prior_tests = 0.0, 0

    def pytest_collection_finish(self, session) -> None:
        self.total = max(self.total, len(session.items))

    @pytest.hookimpl(optionalhook=True)
    def pytest_xdist_node_collection_finished(self, node, ids) -> None:
        self.total = max(self.total, len(ids))

    def pytest_runtest_logreport(self, report) -> None:
        if report.when != "teardown":
            return
        self.done += 1
        now = time.monotonic()
        reporter = self.config.pluginmanager.get_plugin("terminalreporter")
        if now - self.last < self.PERIOD_S or not self.total or reporter is None:
            return
        self.last = now
        elapsed = now - self.start
        # The slowest tests run first, so the count done says little early on: until the last
        # measured whole run's time (docs/bench/suite.json) is spent, what is left of it is
        # the estimate; past it, the rate so far.
        left = elapsed / self.done * max(self.total - self.done, 0)
        whole = self.total >= 0.9 * self.prior_tests  # (not a selection of the tests)
        if self.prior_s and whole and elapsed < self.prior_s:
            left = self.prior_s - elapsed
        reporter.write(  # on a line of its own, between the dots of -q
            f"\nprogress: {self.done} of {self.total} tests in {elapsed:.0f} s; "
            f"about {left / 60:.1f} min left\n"
        )


def pytest_configure(config):
    # On the controller only (not on an xdist worker), and not with -q -q.
    if not hasattr(config, "workerinput") and config.getoption("verbose") > -2:
        config.pluginmanager.register(_Progress(config), "satfault-progress")
