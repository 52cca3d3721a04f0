"""satfault sweep: expansion of the axes, the results table, resuming, Dask, the heat map.

The runs are 0.2-0.3 s of simulated time (about half a second of wall time each), on grids of
a few points.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import DIAGRAMS, assert_one_line_error, satfault

from satfault_drake import golden
from satfault_drake.cli import main
from satfault_drake.files import parse_set
from satfault_drake.scenario import dump_scenario, load_scenario
from satfault_drake.sweep import (
    RESULTS_FILE,
    SweepError,
    load_sweep,
    plot_heatmap,
    point_overrides,
    read_results,
    run_sweep,
)

PROPOSED = DIAGRAMS / "fig3_proposed_sat_fault.yaml"
LAW6 = DIAGRAMS / "fig1_law6_saturation.yaml"


def write_sweep(folder: Path, text: str, name: str = "sweep.yaml") -> Path:
    """A sweep file in ``folder`` whose scenario files are given relative to it."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "fig3.yaml").write_text(PROPOSED.read_text())
    (folder / "law6.yaml").write_text(LAW6.read_text())
    path = folder / name
    path.write_text(text)
    return path


TINY = """
name: tiny
scenarios: [fig3.yaml]
set: ["duration=0.3"]
axes:
  - field: actuator.delta
    values: [0.0, 0.5]
  - field: "actuator.u_max[1]"
    values: [20, -1]
"""


# --------------------------------------------------------------------------------------------
# Expansion of the axes.


def test_grid_is_every_combination_first_axis_slowest(tmp_path):
    sweep = load_sweep(
        write_sweep(
            tmp_path,
            """
scenarios: [fig3.yaml, law6.yaml]
axes:
  - {field: actuator.delta, linspace: [0.0, 0.6, 4]}
  - {field: actuator.u_max, values: [10, 40]}
  - {field: controller.gains.Gamma, geomspace: [1, 100, 3]}
""",
        )
    )
    deltas = [0.0, 0.2, 0.4, 0.6]
    np.testing.assert_allclose([a.values for a in sweep.axes][0], deltas, rtol=0, atol=1e-15)
    np.testing.assert_allclose(sweep.axes[2].values, [1.0, 10.0, 100.0], rtol=1e-14)
    expected = list(itertools.product(sweep.axes[0].values, [10.0, 40.0], sweep.axes[2].values))
    assert sweep.points == expected
    assert sweep.num_runs == 2 * 24
    assert [s.name for s in sweep.scenarios] == ["fig3_proposed_sat_fault", "fig1_law6_saturation"]
    # The scenario files were found relative to the sweep file.
    assert sweep.scenario_files == [tmp_path / "fig3.yaml", tmp_path / "law6.yaml"]


def test_random_sample_is_reproducible_and_within_its_bounds(tmp_path):
    text = """
scenarios: [fig3.yaml]
mode: random
samples: 50
seed: {seed}
axes:
  - {{field: actuator.delta, uniform: [0.1, 0.6]}}
  - {{field: controller.gains.Gamma, loguniform: [1, 100]}}
  - {{field: actuator.u_max, values: [10, 25, 40]}}
"""
    a = load_sweep(write_sweep(tmp_path, text.format(seed=7), "a.yaml"))
    again = load_sweep(write_sweep(tmp_path, text.format(seed=7), "b.yaml"))
    other = load_sweep(write_sweep(tmp_path, text.format(seed=8), "c.yaml"))
    assert len(a.points) == 50
    assert a.points == again.points
    assert a.digest == again.digest
    assert a.points != other.points and a.digest != other.digest
    delta, gamma, u_max = (np.array(c) for c in zip(*a.points, strict=True))
    assert delta.min() >= 0.1 and delta.max() < 0.6
    assert gamma.min() >= 1 and gamma.max() <= 100
    # log-uniform: about half the draws below the geometric mean 10, not a tenth of them.
    assert 15 <= (gamma < 10).sum() <= 35
    assert set(u_max) <= {10.0, 25.0, 40.0} and len(set(u_max)) == 3


def test_a_list_field_given_one_number_is_broadcast_and_an_index_sets_one_entry(tmp_path):
    sweep = load_sweep(
        write_sweep(
            tmp_path,
            """
scenarios: [fig3.yaml]
axes:
  - {field: actuator.u_max, values: [12]}
  - {field: "actuator.delta[1]", values: [0.45]}
  - {field: "controller.gains.K_s[0]", values: [7]}
  - {field: "controller.gains.K_s[1]", values: [8]}
  - {field: duration, values: [0.25]}
""",
        )
    )
    (values,) = sweep.points
    overrides = point_overrides(sweep, values)
    # The point's overrides are in the language of `satfault run --set`...
    assert overrides == {
        "actuator.u_max": 12.0,
        "actuator.delta[1]": 0.45,
        "controller.gains.K_s[0]": 7.0,
        "controller.gains.K_s[1]": 8.0,
        "duration": 0.25,
    }
    # ... and the scenario loader applies them as the run sees them.
    run = load_scenario(data=dump_scenario(sweep.scenarios[0]), overrides=overrides)
    assert run.actuator.u_max == [12.0, 12.0]
    assert run.actuator.delta == [0.2, 0.45]  # entry 0 is the scenario file's
    assert run.controller.gains.K_s == [7.0, 8.0]  # two axes on one list combine
    assert run.duration == 0.25


BAD_SWEEPS = {
    "unknown top field": ("scenarios: [fig3.yaml]\nax: []\n", "ax: unknown field"),
    "no axes": ("scenarios: [fig3.yaml]\n", "axes: missing"),
    "no scenarios": ("axes: [{field: duration, values: [1]}]\n", "scenarios: missing"),
    "missing scenario file": (
        "scenarios: [nope.yaml]\naxes: [{field: duration, values: [1]}]\n",
        "scenarios[0]",
    ),
    "unknown scenario field": (
        "scenarios: [fig3.yaml]\naxes: [{field: actuator.umax, values: [1]}]\n",
        "axes[0].field: 'actuator.umax' is not a scenario field",
    ),
    "numbers for a text field": (
        "scenarios: [fig3.yaml]\naxes: [{field: controller.law, values: [1]}]\n",
        "axes[0].values: [1.0] is not allowed; controller.law is a text field; give its values "
        "as choices",
    ),
    "choices for a number": (
        "scenarios: [fig3.yaml]\naxes: [{field: duration, choices: [short]}]\n",
        "axes[0].choices: ['short'] is not allowed; choices are for a text field",
    ),
    "a choice twice": (
        "scenarios: [fig3.yaml]\naxes: [{field: controller.law, choices: [aux, aux]}]\n",
        "axes[0].choices",
    ),
    "index of a text field": (
        "scenarios: [fig3.yaml]\naxes: [{field: 'controller.law[0]', choices: [aux]}]\n",
        "controller.law is a text field, not a list to index",
    ),
    "a field that is neither": (
        "scenarios: [fig3.yaml]\naxes: [{field: simulator.use_error_control, values: [1]}]\n",
        "a text field (with choices) can be swept",
    ),
    "index of a number": (
        "scenarios: [fig3.yaml]\naxes: [{field: 'duration[0]', values: [1]}]\n",
        "axes[0].field",
    ),
    "index out of range": (
        "scenarios: [fig3.yaml]\naxes: [{field: 'actuator.delta[2]', values: [0.1]}]\n",
        "axes[0].field",
    ),
    "two forms": (
        "scenarios: [fig3.yaml]\naxes: [{field: duration, values: [1], linspace: [1, 2, 3]}]\n",
        "axes[0]: give exactly one of",
    ),
    "uniform in a grid": (
        "scenarios: [fig3.yaml]\naxes: [{field: duration, uniform: [1, 2]}]\n",
        "axes[0].uniform: only in mode random",
    ),
    "bad linspace count": (
        "scenarios: [fig3.yaml]\naxes: [{field: duration, linspace: [1, 2, 2.5]}]\n",
        "axes[0].linspace",
    ),
    "value of the wrong type": (
        "scenarios: [fig3.yaml]\naxes: [{field: duration, values: [fast]}]\n",
        "axes[0].values[0]: expected a number",
    ),
    "bad mode": (
        "scenarios: [fig3.yaml]\nmode: latin\naxes: [{field: duration, values: [1]}]\n",
        "mode: 'latin' is not allowed",
    ),
    "random without samples": (
        "scenarios: [fig3.yaml]\nmode: random\naxes: [{field: duration, uniform: [1, 2]}]\n",
        "samples",
    ),
    "bad metric": (
        "scenarios: [fig3.yaml]\nmetric: speed\naxes: [{field: duration, values: [1]}]\n",
        "metric: 'speed' is not allowed",
    ),
    "set of an unknown field": (
        "scenarios: [fig3.yaml]\nset: [durashun=1]\naxes: [{field: duration, values: [1]}]\n",
        "durashun: unknown field",
    ),
    "set without =": (
        "scenarios: [fig3.yaml]\nset: [duration]\naxes: [{field: duration, values: [1]}]\n",
        "set[0]",
    ),
    "same scenario twice": (
        "scenarios: [fig3.yaml, fig3.yaml]\naxes: [{field: duration, values: [1]}]\n",
        "scenarios[1]",
    ),
}


@pytest.mark.parametrize("case", BAD_SWEEPS, ids=list(BAD_SWEEPS))
def test_a_bad_sweep_file_is_one_line_naming_the_field_and_writes_nothing(tmp_path, capsys, case):
    text, needle = BAD_SWEEPS[case]
    path = write_sweep(tmp_path / "in", text)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    assert_one_line_error(capsys.readouterr().err, needle)
    assert not out.exists()
    with pytest.raises(SweepError, match=r"\S"):
        load_sweep(path)


def test_bad_options_are_refused_before_anything_is_written(tmp_path, capsys):
    path = write_sweep(tmp_path / "in", TINY)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "0"]) == 2
    assert_one_line_error(capsys.readouterr().err, "--workers")
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--scheduler", "x"]) == 2
    assert_one_line_error(capsys.readouterr().err, "not allowed with argument")
    assert not out.exists()


# --------------------------------------------------------------------------------------------
# The table.


def test_rows_hold_inputs_status_and_metrics_and_a_refused_point_is_a_rejected_row(tmp_path):
    out = tmp_path / "out"
    result = run_sweep(write_sweep(tmp_path / "in", TINY), out, workers=2)
    rows = read_results(out / RESULTS_FILE)
    with open(out / RESULTS_FILE, newline="") as f:
        header = next(csv.reader(f))
    assert header[:11] == [
        "point", "scenario", "law", "actuator.delta", "actuator.u_max[1]",
        "status", "reason", "t_end", "wall_s", "build_s", "warnings",
    ]  # fmt: skip
    for column in ("mean_e_tail", "max_abs_tau_applied_0", "max_abs_tau_applied_1", "rms_e"):
        assert column in header
    assert len(rows) == 4
    assert sorted((r["point"], r["actuator.delta"], r["actuator.u_max[1]"]) for r in rows) == [
        (0, 0.0, 20.0),
        (1, 0.0, -1.0),
        (2, 0.5, 20.0),
        (3, 0.5, -1.0),
    ]
    for row in rows:
        assert row["scenario"] == "fig3_proposed_sat_fault" and row["law"] == "proposed"
        if row["actuator.u_max[1]"] < 0:
            assert row["status"] == "rejected"
            assert row["reason"].startswith("actuator.u_max: [25.0, -1.0] is not allowed")
            assert row["mean_e_tail"] is None and row["t_end"] is None
        else:
            assert row["status"] == "completed" and row["reason"] == ""
            assert row["t_end"] == pytest.approx(0.3)
            assert row["wall_s"] > 0 and math.isfinite(row["mean_e_tail"])
            # The point's values were what ran: the torque of joint 2 stays within its 20 N·m
            # (it reaches it), that of joint 1 within the file's 25 N·m.
            assert row["max_abs_tau_applied_1"] == pytest.approx(20.0)
            assert row["max_abs_tau_applied_0"] <= 25.0
    by_delta = {r["actuator.delta"]: r for r in rows if r["status"] == "completed"}
    assert by_delta[0.0]["mean_e_tail"] != by_delta[0.5]["mean_e_tail"]
    # The returned rows are the table's, sorted by point.
    assert result.rows == sorted(rows, key=lambda r: r["point"])
    assert result.ran == 4 and result.skipped == 0
    assert (out / "sweep.yaml").read_text().startswith("# sweep digest: ")
    assert load_sweep(out / "sweep.yaml").digest == load_sweep(tmp_path / "in/sweep.yaml").digest


def metric_cells(path: Path) -> dict[tuple[str, str], list[str]]:
    """Each run's cells but the timings, as written (exact text of each float)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    drop = {"wall_s", "build_s"}
    return {(r["scenario"], r["point"]): [v for k, v in r.items() if k not in drop] for r in rows}


PARALLEL = """
name: parallel
scenarios: [fig3.yaml, law6.yaml]
set: ["duration=0.2"]
axes:
  - {field: actuator.delta, values: [0.0, 0.3]}
  - {field: actuator.u_max, values: [15, 30]}
"""


@pytest.fixture(scope="module")
def parallel_sweep(tmp_path_factory) -> Path:
    """The PARALLEL sweep run once on two local worker processes, for the tests that compare
    another way of running it with it (one xdist group, so one worker runs it once); its
    results file."""
    where = tmp_path_factory.mktemp("parallel_sweep")
    path = write_sweep(where / "in", PARALLEL)
    run_sweep(path, where / "parallel", workers=2, heatmap=False)
    return where / "parallel" / RESULTS_FILE


@pytest.mark.xdist_group("parallel_sweep")
def test_a_parallel_sweep_gives_the_serial_results_bit_for_bit(tmp_path, parallel_sweep):
    path = write_sweep(tmp_path / "in", PARALLEL)
    run_sweep(path, tmp_path / "serial", workers=1, heatmap=False)
    serial = metric_cells(tmp_path / "serial" / RESULTS_FILE)
    parallel = metric_cells(parallel_sweep)
    assert len(serial) == 8
    assert parallel == serial


# --------------------------------------------------------------------------------------------
# Resuming.

RESUME = """
name: resume
scenarios: [fig3.yaml]
set: ["duration=0.3"]
axes:
  - {field: actuator.delta, linspace: [0.0, 0.5, 6]}
  - {field: actuator.u_max, values: [20, 30]}
"""


def _data_rows(path: Path) -> int:
    if not path.exists():
        return 0
    return max(0, path.read_bytes().count(b"\n") - 1)


def test_a_killed_sweep_continues_where_it_stopped(tmp_path):
    path = write_sweep(tmp_path / "in", RESUME)
    out = tmp_path / "out"
    results = out / RESULTS_FILE
    command = [sys.executable, "-m", "satfault_drake.cli", "sweep", str(path), "--out", str(out)]
    # A session of its own, so the kill takes its worker processes too (as a killed job's).
    proc = subprocess.Popen(
        [*command, "--workers", "1"],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    try:
        while _data_rows(results) < 3 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    before = {(r["point"]): r for r in read_results(results)}
    assert 3 <= len(before) < 12, "the sweep was not killed mid-way"
    # A kill in the middle of a line: the cut-short row is dropped, and its point reruns.
    with open(results, "a") as f:
        f.write("99,fig3_proposed_sat_fault,proposed,0.1")
    rerun = satfault(*command[3:])
    assert rerun.returncode == 0, rerun.stderr
    assert f"{12 - len(before)} run now" in rerun.stdout
    assert f"{len(before)} already done" in rerun.stdout
    after = read_results(results)
    assert sorted(r["point"] for r in after) == list(range(12))  # each exactly once
    for row in after:
        if row["point"] in before:
            assert row == before[row["point"]]  # kept, not recomputed (same wall_s)
    again = satfault(*command[3:])
    assert again.returncode == 0 and "0 run now" in again.stdout
    assert read_results(results) == after


def test_a_folder_of_another_sweep_is_refused_unless_force(tmp_path, capsys):
    out = tmp_path / "out"
    first = write_sweep(tmp_path / "a", TINY)
    run_sweep(first, out, workers=1, heatmap=False)
    table = (out / RESULTS_FILE).read_bytes()
    other = write_sweep(tmp_path / "b", TINY.replace("[0.0, 0.5]", "[0.0, 0.4]"))
    assert main(["sweep", str(other), "--out", str(out), "--quiet"]) == 2
    assert_one_line_error(capsys.readouterr().err, "holds another sweep", "--force")
    assert (out / RESULTS_FILE).read_bytes() == table
    # A changed scenario file makes another sweep too, even with the same sweep file.
    scenario = tmp_path / "a" / "fig3.yaml"
    scenario.write_text(scenario.read_text().replace("K_xi: [3.0, 3.0]", "K_xi: [3.5, 3.5]"))
    assert main(["sweep", str(first), "--out", str(out), "--quiet"]) == 2
    assert_one_line_error(capsys.readouterr().err, "holds another sweep")
    # A folder of other files is refused as well.
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "notes.txt").write_text("mine")
    assert main(["sweep", str(other), "--out", str(tmp_path / "c"), "--quiet"]) == 2
    assert_one_line_error(capsys.readouterr().err, "not a sweep's")
    # --force starts the new sweep there and keeps the old table under another name.
    assert main(["sweep", str(other), "--out", str(out), "--quiet", "--force"]) == 0
    kept = list(out.glob("results-replaced-*.csv"))
    assert len(kept) == 1 and kept[0].read_bytes() == table
    assert sorted({r["actuator.delta"] for r in read_results(out / RESULTS_FILE)}) == [0.0, 0.4]


def test_another_metric_redraws_the_heat_map_without_rerunning(tmp_path):
    out = tmp_path / "out"
    first = run_sweep(write_sweep(tmp_path / "a", TINY), out, workers=1)
    other = write_sweep(tmp_path / "b", TINY + "metric: max_e\n")
    second = run_sweep(other, out, workers=1)
    assert second.ran == 0 and second.skipped == 4
    assert second.rows == first.rows
    assert "metric: max_e" in (out / "sweep.yaml").read_text()
    fig = plot_heatmap(load_sweep(other), second.rows)
    assert fig.axes[-1].get_ylabel() == "max_e [m]"  # the colour bar, with its unit


# --------------------------------------------------------------------------------------------
# Dask.


@pytest.mark.xdist_group("parallel_sweep")
def test_the_sweep_runs_unchanged_on_a_dask_cluster(tmp_path, capsys, parallel_sweep):
    import distributed

    path = write_sweep(tmp_path / "in", PARALLEL)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address
        args = ["sweep", str(path), "--out", str(tmp_path / "dask"), "--scheduler", address]
        assert main(args) == 0
        with distributed.Client(address) as client:
            tasks = client.run_on_scheduler(
                lambda dask_scheduler: sorted(str(k) for k in dask_scheduler.task_prefixes)
            )
    assert any("satfault-sweep" in t for t in tasks), tasks  # the runs went to the cluster
    assert "8 runs (8 completed)" in capsys.readouterr().out
    assert metric_cells(tmp_path / "dask" / RESULTS_FILE) == metric_cells(parallel_sweep)
    assert (tmp_path / "dask" / "heatmap.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_an_unreachable_scheduler_is_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch):
    from satfault_drake.sweep import executors

    monkeypatch.setattr(executors, "SCHEDULER_TIMEOUT_S", 1.0)  # (10 s: the same refusal, later)
    path = write_sweep(tmp_path / "in", TINY)
    out = tmp_path / "out"
    args = ["sweep", str(path), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9"]
    assert main(args) == 2
    assert_one_line_error(capsys.readouterr().err, "--scheduler tcp://127.0.0.1:9: cannot connect")
    assert not out.exists()


# --------------------------------------------------------------------------------------------
# The heat map.


def test_the_heat_map_is_written_with_a_panel_per_scenario(tmp_path):
    out = tmp_path / "out"
    result = run_sweep(write_sweep(tmp_path / "in", TINY), out, workers=1)
    assert result.heatmap == out / "heatmap.png"
    assert result.heatmap.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    sweep = load_sweep(tmp_path / "in" / "sweep.yaml")
    fig = plot_heatmap(sweep, result.rows)
    panel = fig.axes[0]
    texts = [t.get_text() for t in panel.texts]
    assert texts.count("R") == 2  # the two rejected points are marked
    assert "R = rejected" in fig._suptitle.get_text()
    grid = panel.collections[0].get_array()
    assert grid.shape == (2, 2) and int(np.ma.count_masked(grid)) == 2


def test_the_heat_map_of_a_random_sweep_uses_a_log_scale_when_the_metric_spans_decades(
    tmp_path,
):
    sweep = load_sweep(
        write_sweep(
            tmp_path,
            """
scenarios: [fig3.yaml, law6.yaml]
mode: random
samples: 4
axes:
  - {field: actuator.delta, uniform: [0.0, 0.5]}
  - {field: actuator.u_max, uniform: [10, 40]}
""",
        )
    )
    rows = []
    for k, (delta, u) in enumerate(sweep.points):
        for s, value in (("fig3_proposed_sat_fault", 1e-4 * 10**k), ("fig1_law6_saturation", 1)):
            status = "diverged" if (k, s) == (3, "fig1_law6_saturation") else "completed"
            rows.append(
                {"point": k, "scenario": s, "actuator.delta": delta, "actuator.u_max": u,
                 "status": status, "mean_e_tail": value}
            )  # fmt: skip
    fig = plot_heatmap(sweep, rows)
    assert "log scale" in fig.axes[-1].get_ylabel()  # the colour bar
    law6_panel = fig.axes[1]
    assert [t.get_text() for t in law6_panel.texts] == ["D"]
    linear = [dict(r, mean_e_tail=1.0 + 0.1 * r["point"]) for r in rows]
    assert "log" not in plot_heatmap(sweep, linear).axes[-1].get_ylabel()


LAWS = """
name: laws
scenarios: [fig3.yaml]
set: ["duration=0.2"]
axes:
  - field: controller.law
    choices: [proposed, aux, no_such_law]
  - field: actuator.delta
    values: [0.0, 0.3]
"""


def test_a_text_field_is_swept_over_its_choices_and_resumes(tmp_path):
    path = write_sweep(tmp_path / "in", LAWS)
    sweep = load_sweep(path)
    assert sweep.axes[0].is_text and sweep.axes[0].values == ["proposed", "aux", "no_such_law"]
    assert sweep.points[:2] == [("proposed", 0.0), ("proposed", 0.3)]
    base = sweep.scenarios[0]
    assert point_overrides(sweep, ("aux", 0.3)) == {"controller.law": "aux", "actuator.delta": 0.3}
    run = load_scenario(data=dump_scenario(base), overrides=point_overrides(sweep, ("aux", 0.3)))
    assert run.controller.law == "aux" and run.actuator.delta == [0.3, 0.3]
    out = tmp_path / "out"
    result = run_sweep(path, out, workers=1)
    assert result.ran == 6
    rows = {(r["controller.law"], r["actuator.delta"]): r for r in result.rows}
    # The law column is the point's law; a choice the field does not allow is a rejected row.
    for law in ("proposed", "aux"):
        for delta in (0.0, 0.3):
            assert rows[(law, delta)]["law"] == law
            assert rows[(law, delta)]["status"] == "completed"
    bad = rows[("no_such_law", 0.0)]
    assert bad["status"] == "rejected" and "controller.law" in bad["reason"]
    # The two laws differ at the same point: the field reached the run.
    assert rows[("proposed", 0.3)]["mean_e_tail"] != rows[("aux", 0.3)]["mean_e_tail"]
    # The table reads back with the text column as text, and a second run resumes: nothing
    # left to run.
    table = read_results(out / RESULTS_FILE, ["controller.law"])
    assert {r["controller.law"] for r in table} == {"proposed", "aux", "no_such_law"}
    assert {r["controller.law"] for r in read_results(out / RESULTS_FILE)} == {
        "proposed",
        "aux",
        "no_such_law",
    }
    again = run_sweep(path, out, workers=1)
    assert again.ran == 0 and again.skipped == 6
    fig = plot_heatmap(sweep, again.rows)
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert labels == ["proposed", "aux", "no_such_law"]


def test_a_random_sweep_draws_its_choices_reproducibly(tmp_path):
    text = """
scenarios: [fig3.yaml]
mode: random
samples: 12
seed: 4
axes:
  - {field: controller.sign_function, choices: [sgn, tanh]}
  - {field: actuator.delta, uniform: [0.0, 0.5]}
"""
    first = load_sweep(write_sweep(tmp_path / "a", text))
    second = load_sweep(write_sweep(tmp_path / "b", text))
    assert first.points == second.points
    assert {p[0] for p in first.points} == {"sgn", "tanh"}
    assert all(isinstance(p[1], float) and 0.0 <= p[1] < 0.5 for p in first.points)
    assert first.digest == second.digest
    # Its heat map places each run at its choice (random mode: a point per run).
    rows = [
        {
            "scenario": first.scenarios[0].name,
            "status": "completed",
            "controller.sign_function": law,
            "actuator.delta": delta,
            "mean_e_tail": 1e-3 + delta,
        }
        for law, delta in first.points
    ]
    panel = plot_heatmap(first, rows).axes[0]
    assert [t.get_text() for t in panel.get_xticklabels()] == ["sgn", "tanh"]
    x = panel.collections[0].get_offsets()[:, 0]
    np.testing.assert_array_equal(x, [["sgn", "tanh"].index(p[0]) for p in first.points])


def test_golden_and_svg_checks_skip_sweep_files():
    names = golden.scenario_names(DIAGRAMS)
    shipped = sorted(DIAGRAMS.glob("sweep_*.yaml"))
    assert {p.stem for p in shipped} >= {"sweep_fault_severity", "sweep_touch_mass"}
    for path in shipped:
        assert path.stem not in names
        load_sweep(path)  # every shipped sweep loads
        assert load_sweep(path.stem).digest == load_sweep(path).digest  # also by its name
        assert (DIAGRAMS / "figures" / f"{path.stem}.png").is_file()


# --------------------------------------------------------------------------------------------
# Issue 16: units on the heat map, results.csv in point order, one override language.


def test_the_heat_map_axes_and_colour_bar_carry_units(tmp_path):
    sweep = load_sweep(
        write_sweep(
            tmp_path,
            """
scenarios: [fig3.yaml]
axes:
  - {field: duration, values: [1, 2]}
  - {field: "actuator.u_max[1]", values: [20, 30]}
  - {field: actuator.delta, values: [0.1]}
metric: max_abs_tau_applied_1
""",
        )
    )
    rows = [
        {"point": k, "scenario": sweep.scenarios[0].name, "status": "completed",
         "duration": d, "actuator.u_max[1]": u, "actuator.delta": x,
         "max_abs_tau_applied_1": u}
        for k, (d, u, x) in enumerate(sweep.points)
    ]  # fmt: skip
    fig = plot_heatmap(sweep, rows)
    panel, bar = fig.axes[0], fig.axes[-1]
    assert panel.get_xlabel() == "duration [s]"  # from the schema comment "Simulated duration [s]"
    assert panel.get_ylabel() == "actuator.u_max[1] [N·m]"  # "Torque limits ū per joint [N m]"
    assert bar.get_ylabel() == "max_abs_tau_applied_1 [N·m]"  # simulate.METRICS
    # A dimensionless field has no unit (and no empty brackets).
    from satfault_drake.sweep.heatmap import field_unit, metric_unit

    assert field_unit("actuator.delta") == "" and field_unit("controller.gains.K_s") == ""
    assert field_unit("trajectory.rate") == "m/s" and field_unit("limits.max_velocity") == "rad/s"
    assert metric_unit("mean_e_tail") == "m" and metric_unit("final_delta_hat_0") == ""


def test_every_declared_metric_has_a_unit():
    # (The names against what metrics() computes: tests/test_files.py.)
    from satfault_drake.simulate import METRIC_UNITS, METRICS

    assert list(METRIC_UNITS) == list(METRICS)


ORDER = """
name: order
scenarios: [fig3.yaml]
axes:
  - {field: duration, values: [1.2, 0.1, 0.15, 0.2]}
"""


def test_results_are_in_point_order_whatever_order_the_runs_end_in(tmp_path):
    out = tmp_path / "out"
    # Point 0 runs longest, so with two workers it ends after the others.
    result = run_sweep(write_sweep(tmp_path / "in", ORDER), out, workers=2, heatmap=False)
    assert [r["point"] for r in result.rows] == [0, 1, 2, 3]
    assert [r["point"] for r in read_results(out / RESULTS_FILE)] == [0, 1, 2, 3]
    assert read_results(out / RESULTS_FILE) == result.rows


def test_a_sweeps_set_and_axes_speak_the_language_of_run_set(tmp_path, capsys):
    # (`satfault run --set` itself: tests/test_newcomer.py.) A sweep's `set` takes the forms.
    path = write_sweep(
        tmp_path / "in",
        'scenarios: [fig3.yaml]\nset: ["actuator.u_max[1]=20", "actuator.delta=0.1"]\n'
        'axes: [{field: "controller.gains.K_s[0]", values: [7]}]\n',
    )
    sweep = load_sweep(path)
    swept = sweep.scenarios[0]
    assert swept.actuator.u_max == [25.0, 20.0] and swept.actuator.delta == [0.1, 0.1]
    # An axis's point is the same override as `--set` gives: the run sees what --set would.
    overrides = point_overrides(sweep, sweep.points[0])
    assert overrides == {"controller.gains.K_s[0]": 7.0}
    via_set = load_scenario(PROPOSED, overrides={**parse_set(sweep.config.set), **overrides})
    via_sweep = load_scenario(data=dump_scenario(swept), overrides=overrides)
    assert dump_scenario(via_sweep) == dump_scenario(via_set)
    assert via_sweep.controller.gains.K_s == [7.0, 5.0]
    # A bad entry in `set` is one line naming the scenario and the field.
    bad = write_sweep(
        tmp_path / "bad",
        'scenarios: [fig3.yaml]\nset: ["actuator.u_max[2]=1"]\n'
        "axes: [{field: duration, values: [1]}]\n",
    )
    assert main(["sweep", str(bad), "--out", str(tmp_path / "out")]) == 2
    assert_one_line_error(
        capsys.readouterr().err, "scenarios[0] (fig3.yaml with set): actuator.u_max[2]: 1 is not"
    )
    assert not (tmp_path / "out").exists()
