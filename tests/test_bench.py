"""The benchmark command: its report and table, on a short run (the real numbers are in the
README's performance section, measured with `satfault bench`)."""

from __future__ import annotations

import json

import pytest
from conftest import satfault, scenario_path

from satfault_drake.bench import SCIPY_RTOLS, compiled_regressor, count_callbacks
from satfault_drake.robot import RobotModel
from satfault_drake.scenario import load_scenario
from satfault_drake.systems.compiled import compiler


def test_bench_reports_drake_against_scipy_at_equal_accuracy(tmp_path):
    out = tmp_path / "bench.json"
    proc = satfault(
        "bench", scenario_path("fig3_proposed_sat_fault"), "--repeats", "2",
        "--set", "duration=0.5", "--out", out,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    (row,) = report["rows"]
    assert row["scenario"] == "fig3_proposed_sat_fault" and row["duration"] == 0.5
    assert len(row["drake_wall_runs_s"]) == 2 and row["drake_wall_s"] > 0
    scipy = row["scipy"]
    assert scipy["reached"] and len(scipy["wall_runs_s"]) == 2
    # The scipy side is at least as accurate as the Drake side, at the loosest such rung.
    assert scipy["max_dq"] <= row["drake_max_dq"]
    assert scipy["rtol"] in SCIPY_RTOLS
    assert row["ratio_drake_over_scipy"] == pytest.approx(row["drake_wall_s"] / scipy["wall_s"])
    assert row["realtime_factor"] == pytest.approx(0.5 / row["drake_wall_s"])
    assert report["import_s"] > 0
    measures = {(v["scenario"], v["measure"]) for v in report["targets"]}
    assert ("fig3_proposed_sat_fault", "Drake/scipy wall") in measures
    assert ("fig3_proposed_sat_fault", "build [s]") in measures
    # The printed table has the row and the verdicts.
    assert "| fig3_proposed_sat_fault |" in proc.stdout and "| target |" in proc.stdout


def test_a_looser_scipy_rung_is_less_accurate_than_drake(tmp_path):
    # The chosen rung is the loosest that matches Drake: the one before it (if any) does not.
    from satfault_drake.bench import TIGHT, _max_dq
    from satfault_drake.reference_sim import simulate_reference

    out = tmp_path / "bench.json"
    proc = satfault(
        "bench", scenario_path("ideal"), "--repeats", "1", "--set", "duration=0.5",
        "--out", out,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    row = json.loads(out.read_text())["rows"][0]
    k = SCIPY_RTOLS.index(row["scipy"]["rtol"])
    assert k > 0  # Drake at accuracy 1e-7 is more accurate than RK45 at rtol 1e-3
    scenario = load_scenario(scenario_path("ideal"), overrides={"duration": 0.5})
    tight = simulate_reference(scenario, **TIGHT)
    looser = simulate_reference(
        scenario, method="RK45", rtol=SCIPY_RTOLS[k - 1], atol=SCIPY_RTOLS[k - 1] / 100
    )
    assert _max_dq(looser["q"], tight["q"]) > row["drake_max_dq"]


def test_callbacks_are_counted_per_derivative_evaluation():
    scenario = load_scenario(
        scenario_path("fig3_proposed_sat_fault"), overrides={"backend": "python"}
    )
    counts = count_callbacks(scenario, 0.05)
    # With Python blocks every evaluation of the plant's derivatives pulls the actuator, the
    # compensation, the controller, the regressor, the reference and the estimators' rates
    # through Python (the symbolic blocks make none: tests/test_backends.py).
    assert counts["callbacks_per_evaluation"] >= 8
    assert counts["callback_run_derivative_evaluations"] > 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--repeats", "0", "--out", "b.json"], "--repeats: 0 is not allowed"),
        (["--out", "b.txt"], "a .json file"),
        (["nowhere.yaml", "--out", "b.json"], "nowhere.yaml: no such scenario file"),
        (["--monte-carlo", "3", "--out", "b.json"], "--monte-carlo: allowed with --arms only"),
        (["--arms", "--monte-carlo", "0", "--out", "b.json"], "--monte-carlo: 0 is not allowed"),
    ],
)
def test_bench_rejects_bad_input(tmp_path, args, message):
    proc = satfault("bench", *args, cwd=tmp_path)
    assert proc.returncode == 2
    assert message in proc.stderr and proc.stderr.count("\n") == 1
    assert not (tmp_path / "b.json").exists()


def test_bench_refuses_to_overwrite_a_report(tmp_path):
    (tmp_path / "b.json").write_text("{}")
    proc = satfault("bench", "--out", "b.json", cwd=tmp_path)
    assert proc.returncode == 2 and "--force" in proc.stderr
    assert (tmp_path / "b.json").read_text() == "{}"


def test_bench_arms_gives_the_cost_against_the_arms_size(tmp_path):
    out = tmp_path / "arms.json"
    result = satfault(
        "bench", "--arms", "--backends", "symbolic", "--set", "duration=0.02", "--out", out
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(out.read_text())
    rows = report["arms"]
    assert [r["n"] for r in rows] == [2, 3, 3, 6, 7]
    assert all(r["status"] == "completed" and r["duration"] == 0.02 for r in rows)
    assert all(r["backend"] == "symbolic" and r["us_per_Y"] > 0 for r in rows)
    assert [r["regressor"] for r in rows][-2:] == ["NewtonEulerRegressor"] * 2
    assert "| iiwa14_proposed_sat_fault | 7 | 29 | NewtonEulerRegressor | symbolic |" in (
        result.stdout
    )
    assert len(report["machine"]["load_average"]) == 3  # the machine's load, stated
    refused = satfault("bench", "--arms", "ideal", "--out", tmp_path / "x.json")
    assert refused.returncode == 2 and not (tmp_path / "x.json").exists()
    unknown = satfault("bench", "--arms", "--backends", "gpu", "--out", tmp_path / "x.json")
    assert unknown.returncode == 2 and "--backends: 'gpu' is not allowed" in unknown.stderr
    assert not (tmp_path / "x.json").exists()


@pytest.mark.skipif(compiler() is None, reason="needs a C compiler")
def test_bench_arms_compiled_row_gives_the_compiled_regressor_and_the_cold_and_cached_build(
    tmp_path,
):
    out = tmp_path / "arms.json"
    result = satfault(
        "bench", "--arms", "--arm", "fig3_proposed_sat_fault", "--backends", "python,compiled",
        "--set", "duration=0.05", "--out", out,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    python, machine = json.loads(out.read_text())["arms"]
    assert (python["backend"], machine["backend"]) == ("python", "compiled")
    assert machine["us_per_Y"] > 0 and machine["derivative_evaluations"] > 0
    assert machine["diagram_cold_build_s"] > 0 and machine["diagram_cached_build_s"] > 0
    assert "diagram_cold_build_s" not in python


def test_the_package_asks_for_one_blas_thread_unless_the_user_chose():
    """OpenBLAS's threads spin after each call and take a core from the single-threaded run;
    importing the package before numpy sets one thread, and a user's setting stays."""
    import os
    import subprocess
    import sys

    code = "import os, satfault_drake; print(os.environ['OPENBLAS_NUM_THREADS'])"
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "1", out.stderr
    env["OPENBLAS_NUM_THREADS"] = "3"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "3", out.stderr


def test_a_discrete_plant_row_gives_its_error_against_the_continuous_plant():
    """The 1 kHz run on a plant discrete at the period: nothing integrated, and the row says
    how far its q is from the same run's on the continuous plant (computed, not zero)."""
    from satfault_drake.bench import bench_scenario, format_table
    from satfault_drake.scenario import load_scenario

    scenario = load_scenario(
        scenario_path("fig3_proposed_sat_fault_1khz"),
        overrides={"backend": "fused", "robot.plant_time_step": 0.001, "duration": 0.5},
    )
    row = bench_scenario(scenario, repeats=1, scipy=False)
    assert row["derivative_evaluations"] == 0 and row["us_per_evaluation"] is None
    assert row["discrete_updates"] >= 500
    assert 0 < row["max_dq_vs_continuous_plant"] < 1e-2
    table = format_table({"import_s": 0.3, "repeats": 1, "rows": [row], "targets": [],
                          "machine": {"load_average": [0, 0, 0], "cpus": 2}})  # fmt: skip
    assert "(backend=fused, plant_time_step=0.001)" in table and "against the same run" in table


@pytest.mark.skipif(compiler() is None, reason="needs a C compiler")
def test_the_benchs_compiled_regressor_is_the_numpy_one():
    import numpy as np

    robot = RobotModel(load_scenario(scenario_path("iiwa14_proposed_sat_fault")).robot)
    kernel, m, p = compiled_regressor(robot)
    rng = np.random.default_rng(4)
    for _ in range(5):
        q, v, b, a = rng.normal(size=(4, robot.n))
        y = np.zeros(p)
        kernel(np.concatenate([q, v, b, a]), 0.0, y)
        want = robot.Y(q, v, b, a)
        assert np.abs(y.reshape(want.shape) - want).max() <= 1e-12 * np.abs(want).max()


def test_the_monte_carlo_points_are_drawn_within_their_ranges_from_their_seed():
    from satfault_drake.bench import MONTE_CARLO_RANGES, monte_carlo_points

    u_max = [80.0, 85.0, 40.0, 35.0, 10.0, 2.0, 3.0]
    points = monte_carlo_points(u_max, 50, seed=4, duration=10.0)
    assert points == monte_carlo_points(u_max, 50, seed=4, duration=10.0)  # reproducible
    assert points != monte_carlo_points(u_max, 50, seed=5, duration=10.0)
    r = MONTE_CARLO_RANGES
    for p in points:
        scale = [a / b for a, b in zip(p["actuator.u_max"], u_max, strict=True)]
        assert all(r["u_max_scale"][0] <= s <= r["u_max_scale"][1] for s in scale)
        assert all(r["delta"][0] <= d <= r["delta"][1] for d in p["actuator.delta"])
        assert r["mass_scale"][0] <= p["robot.mass_scale"] <= r["mass_scale"][1]
        assert r["fault_onset"][0] <= p["actuator.fault_onset"] <= r["fault_onset"][1]
        assert p["duration"] == 10.0
        load_scenario(scenario_path("iiwa14_proposed_sat_fault"), overrides=p)  # a valid point
    # every joint's ū is scaled on its own: the points spread over the ranges
    first = [p["actuator.u_max"][0] / u_max[0] for p in points]
    assert max(first) - min(first) > 0.25
