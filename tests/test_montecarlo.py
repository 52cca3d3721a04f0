"""The Monte Carlo study of the iiwa 14 (diagrams/sweep_iiwa14_monte_carlo.yaml): its file, the
class of each run, the fraction per law, the boundary figure, and its 20-point version on
local workers (killed and resumed) and on a real Dask scheduler and worker on 127.0.0.1.

The runs are the study's 20 first points under law (2) (its scenario's 1 kHz loop, the python
blocks: no compile per point) for 0.02 s, the shortest run whose tail window holds the samples
a class needs at a 1 ms log period.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import DIAGRAMS, assert_one_line_error

from satfault_drake.cli import main
from satfault_drake.simulate import metrics
from satfault_drake.sweep import RESULTS_FILE, SweepError, load_sweep, read_results
from satfault_drake.sweep.config import ClassifyConfig
from satfault_drake.sweep.montecarlo import (
    BOUNDARY_FILE,
    CLASSES,
    CLASSES_CSV,
    CLASSES_JSON,
    add_classes,
    class_summary,
    classify,
    pair_scores,
    plot_boundary,
    summary_table,
)

STUDY = DIAGRAMS / "sweep_iiwa14_monte_carlo.yaml"


def small_study(folder: Path, **changes: object) -> Path:
    """The study file with its scenario paths absolute and ``changes`` applied, in ``folder``."""
    data = yaml.safe_load(STUDY.read_text())
    data["scenarios"] = [str(DIAGRAMS / name) for name in data["scenarios"]]
    for variant in data["variants"]:
        variant["scenario"] = str(DIAGRAMS / variant["scenario"])
    data.update(changes)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "study.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True))
    return path


# --------------------------------------------------------------------------------------------
# The file.


def test_the_study_runs_the_three_laws_at_1000_points_and_its_start_is_a_smaller_study():
    study = load_sweep("sweep_iiwa14_monte_carlo")
    laws = [(s.name, s.controller.law) for s in study.scenarios]
    assert laws == [
        ("iiwa14_proposed_sat_fault", "proposed"),
        ("iiwa14_law2_sat_fault", "ideal"),
        ("iiwa14_law6_sat_fault", "aux"),
    ]
    assert len(study.points) == 1000 and study.num_runs == 3000
    assert {s.duration for s in study.scenarios} == {10.0}
    assert {s.backend for s in study.scenarios} == {"fastest"}
    # The variant is law (2)'s scenario under law (6), with law (6)'s gains for 7 joints.
    law2, law6 = study.scenarios[1], study.scenarios[2]
    assert law6.time_model == law2.time_model and law6.actuator == law2.actuator
    assert law6.controller.gains.K_xi == [3.0] * 7
    columns = [a.column for a in study.axes]
    assert columns[0] == "robot.mass_scale" and "actuator.fault_onset" in columns
    assert "class" in study.columns
    for axis, k in zip(study.axes, range(6), strict=True):
        values = [p[k] for p in study.points]
        assert axis.bounds[0] <= min(values) and max(values) < axis.bounds[1]
    # --samples 20: the study's first 20 points, another digest (another folder).
    small = load_sweep(STUDY, samples=20)
    assert small.points == study.points[:20] and small.digest != study.digest


def test_samples_and_thresholds_are_checked_in_one_line(tmp_path, capsys):
    for samples, needle in ((0, "[1, 1000]"), (1001, "[1, 1000]")):
        code = main(["sweep", str(STUDY), "--samples", str(samples), "--out", str(tmp_path / "o")])
        assert code == 2
        assert_one_line_error(capsys.readouterr().err, "--samples", needle)
    grid = DIAGRAMS / "sweep_fault_severity.yaml"
    assert main(["sweep", str(grid), "--samples", "2", "--out", str(tmp_path / "o")]) == 2
    assert_one_line_error(capsys.readouterr().err, "--samples", "mode random")
    for field, value in (("tracks_below", 0), ("saturated_fraction", 1.5), ("growth_above", 1)):
        bad = small_study(tmp_path / field, classify={field: value})
        with pytest.raises(SweepError, match=rf"^classify\.{field}: "):
            load_sweep(bad)
    # A variant names itself, and its overrides are checked as the sweep's `set` is.
    for variant, needle in (
        ({"name": "", "scenario": "iiwa14_law2_sat_fault.yaml"}, r"^variants\[0\]\.name: "),
        ({"name": "v", "scenario": ""}, r"^variants\[0\]\.scenario: missing"),
        ({"name": "v", "scenario": "iiwa14_law2_sat_fault.yaml", "set": ["x"]},
         r"^variants\[0\]\.set\[0\]: "),
        ({"name": "v", "scenario": "iiwa14_law2_sat_fault.yaml", "set": ["controller.law=nope"]},
         r"^variants\[0\] \(iiwa14_law2_sat_fault.yaml with set\): controller\.law"),
        ({"name": "iiwa14_law2_sat_fault", "scenario": "iiwa14_law2_sat_fault.yaml"},
         r"^variants\[0\].*a second scenario named"),
    ):  # fmt: skip
        bad = small_study(tmp_path / "variant", variants=[variant])
        with pytest.raises(SweepError, match=needle):
            load_sweep(bad)
    # A tail window without the samples a class needs is refused (a result it cannot support).
    short = small_study(tmp_path / "short", set=["duration=0.01"])
    with pytest.raises(SweepError, match=r"^classify: scenario iiwa14_proposed_sat_fault's tail"):
        load_sweep(short)
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------------------------
# The classes, from a row's status and metrics.

CFG = ClassifyConfig(tracks_below=1e-3, saturated_fraction=1.0, growth_above=2.0)


def row(status="completed", t_end=10.0, e=1e-4, sat=0.2, growth=1.0):
    return {
        "status": status,
        "t_end": t_end,
        "mean_e_tail": e,
        "sat_fraction_tail": sat,
        "e_growth_tail": growth,
    }


@pytest.mark.parametrize(
    ("given", "expected"),
    [
        (row(), "tracks"),
        (row(sat=1.0), "tracks"),  # tracking while saturated is tracking
        (row(e=0.05, sat=1.0, growth=5.0), "saturated_throughout"),
        (row(e=0.05, sat=0.99, growth=2.5), "diverged"),  # the error grows
        (row(e=0.05, sat=0.99, growth=1.9), "misses"),
        (row(status="diverged", t_end=1.2, e=math.nan), "diverged"),  # the guard's
        (row(status="stalled", t_end=0.9), "stopped"),
        (row(status="wall_clock_limit", t_end=3.0), "stopped"),
        (row(status="rejected", t_end=None, e=None), "stopped"),
        (row(t_end=9.5), "unclassified"),  # "completed" short of its duration: no tail window
        (row(e=math.nan), "unclassified"),
        (row(e=0.05, sat=math.nan), "unclassified"),  # no limits known: no saturation class
    ],
)
def test_each_class_follows_from_status_and_metrics(given, expected):
    assert classify(given, CFG, duration=10.0) == expected


def test_the_tail_metrics_a_class_reads(tmp_path):
    # A log of 10 s at 10 ms: the tail is the last 10/3 s. ‖e‖ = 1 then 3 in the tail's halves
    # (growth 3); joint 1 at its limit -ū in the first 40 % of the tail samples, joint 0 never.
    t = np.arange(0, 10.0 + 1e-9, 0.01)
    tail = t >= t[-1] - 10.0 / 3.0 - 1e-9
    (index,) = np.nonzero(tail)
    half = index.size // 2
    e = np.zeros((t.size, 3))
    e[index[:half], 0] = 1.0
    e[index[half:], 0] = 3.0
    tau = np.full((t.size, 2), 1.0)
    at_limit = index[: int(0.4 * index.size)]
    tau[at_limit, 1] = -20.0
    log = {"t": t, "e": e, "s": e, "tau_cmd": 2 * tau, "tau_applied": tau}
    log.update(theta_hat=np.ones((t.size, 4)), delta_hat=np.ones((t.size, 2)), xi=tau)
    out = metrics(log, 10.0, [10.0, 20.0])
    assert out["e_growth_tail"] == pytest.approx(3.0)
    assert out["sat_fraction_tail"] == pytest.approx(at_limit.size / index.size)
    assert math.isnan(metrics(log, 10.0)["sat_fraction_tail"])  # no ū: no claim
    assert metrics(log, 10.0, [10.0, math.inf])["sat_fraction_tail"] == 0.0


def test_the_fractions_per_law_count_the_classified_runs_only():
    sweep = load_sweep(STUDY, samples=20)
    names = [s.name for s in sweep.scenarios]
    rows = []
    for k in range(4):
        rows.append({"point": k, "scenario": names[0], "law": "proposed", **row()})
        rows.append({"point": k, "scenario": names[1], "law": "ideal", **row(status="diverged")})
    rows[-1].update(status="stalled")
    rows.append({"point": 4, "scenario": names[0], "law": "proposed", **row(t_end=2.0)})
    add_classes(sweep, rows)
    summary = class_summary(sweep, rows)
    proposed, law2, law6 = summary
    assert proposed["runs"] == 5 and proposed["unclassified"] == 1
    assert proposed["fractions"]["tracks"] == 1.0
    assert law2["fractions"]["diverged"] == 0.75 and law2["fractions"]["stopped"] == 0.25
    assert law2["stopped_by"] == {"stalled": 1}
    assert sum(law2["fractions"].values()) == pytest.approx(1.0)
    assert law6["runs"] == 0 and all(v is None for v in law6["fractions"].values())
    table = summary_table(summary)
    assert "1 unclassified (no tail window)" in table and "stopped: 1 stalled" in table
    assert table.splitlines()[-1].split()[3] == "no"  # "no classified run", not 0 %


def test_the_boundary_is_drawn_in_the_pair_that_separates_tracks_best():
    sweep = load_sweep(STUDY, samples=60)
    names = [s.name for s in sweep.scenarios]
    rows = []
    for k, p in enumerate(sweep.points):
        mass, u4 = p[0], p[4]
        tracks = u4 > 20.0 + 30.0 * (mass - 0.7)  # a boundary in (mass_scale, u_max[3])
        for name in names:
            metrics_of = row() if tracks else row(e=0.1, sat=1.0)
            rows.append({"point": k, "scenario": name, "law": "x", **dict(zip(
                [a.column for a in sweep.axes], p, strict=True)), **metrics_of})  # fmt: skip
    add_classes(sweep, rows)
    scores = pair_scores(sweep, rows)
    assert max(scores, key=scores.__getitem__) == (0, 4)
    fig = plot_boundary(sweep, rows)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 3
    assert panels[0].get_xlabel() == "robot.mass_scale"
    assert panels[0].get_ylabel() == "actuator.u_max[3] [N·m]"
    assert "60 points per law" in fig._suptitle.get_text()
    assert all("60 runs" in ax.get_title() for ax in panels)


# --------------------------------------------------------------------------------------------
# The 20-point version: local workers, killed and resumed, and a real Dask cluster.


def twenty_points(folder: Path) -> Path:
    return small_study(
        folder,
        scenarios=[str(DIAGRAMS / "iiwa14_law2_sat_fault.yaml")],
        variants=[],
        samples=20,
        set=["duration=0.02", "log_period=0.001", "backend=python"],
    )


def _rows(path: Path) -> int:
    return max(0, path.read_bytes().count(b"\n") - 1) if path.exists() else 0


def _stop(proc: subprocess.Popen, group: bool = False) -> None:
    """Stops a process the test started (its group, if it leads one), by PID, in 10 s."""
    with contextlib.suppress(ProcessLookupError):
        (os.killpg if group else os.kill)(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            (os.killpg if group else os.kill)(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _same_results(rows: list[dict]) -> dict[tuple[str, int], dict]:
    """Each row but its timings, by (scenario, point)."""
    drop = {"wall_s", "build_s"}
    return {
        (r["scenario"], r["point"]): {k: v for k, v in r.items() if k not in drop} for r in rows
    }


def test_the_20_point_study_resumes_after_a_kill_and_gives_the_same_classes_on_dask(
    tmp_path, capsys
):
    path = twenty_points(tmp_path / "in")
    out, dask_out = tmp_path / "local", tmp_path / "dask"
    results = out / RESULTS_FILE
    command = ["sweep", str(path), "--out", str(out), "--workers", "1"]
    # Killed mid-way (SIGKILL to its session: the sweep and its worker), then rerun.
    proc = subprocess.Popen(
        [sys.executable, "-m", "satfault_drake.cli", *command],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    try:
        while _rows(results) < 4 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    before = {r["point"]: r for r in read_results(results)}
    assert 4 <= len(before) < 20, "the sweep was not killed mid-way"
    assert all(r["class"] in CLASSES for r in before.values())  # classed as each row is written
    assert main(command) == 0  # rerun (here: its runs in a worker process all the same)
    printed = capsys.readouterr().out
    assert f"{20 - len(before)} run now" in printed
    assert f"{len(before)} already done" in printed
    assert "iiwa14_law2_sat_fault  ideal  20" in printed  # the table of the fractions
    local = read_results(results)
    assert sorted(r["point"] for r in local) == list(range(20))
    for r in local:
        if r["point"] in before:
            assert r == before[r["point"]]  # kept, not rerun (the same wall_s)
    assert (out / CLASSES_JSON).is_file() and (out / CLASSES_CSV).is_file()
    assert (out / BOUNDARY_FILE).read_bytes()[:4] == b"\x89PNG"

    # A real scheduler and worker, processes of their own on 127.0.0.1.
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", str(port), "--no-dashboard"], **quiet,
    )  # fmt: skip
    worker = None
    try:
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--host", "127.0.0.1",
             "--nworkers", "1", "--nthreads", "1", "--no-dashboard", "--no-nanny"], **quiet,
        )  # fmt: skip
        import distributed

        deadline = time.monotonic() + 60
        while True:  # the scheduler listening, then the worker joined
            try:
                with distributed.Client(address, timeout="5s") as client:
                    client.wait_for_workers(1, timeout=max(deadline - time.monotonic(), 1))
                break
            except OSError:
                if time.monotonic() > deadline or scheduler.poll() is not None:
                    raise
                time.sleep(0.2)
        code = main(["sweep", str(path), "--out", str(dask_out), "--scheduler", address])
    finally:
        if worker is not None:
            _stop(worker)
        _stop(scheduler)
    assert code == 0
    assert "20 runs (" in capsys.readouterr().out
    remote = read_results(dask_out / RESULTS_FILE)
    assert _same_results(remote) == _same_results(local)  # the same classes, the same metrics
    assert (dask_out / CLASSES_CSV).read_text() == (out / CLASSES_CSV).read_text()


def test_classify_added_to_a_finished_sweep_classifies_its_rows_without_rerunning(tmp_path):
    from satfault_drake.sweep import run_sweep

    text = (
        f"scenarios: [{DIAGRAMS / 'fig3_proposed_sat_fault.yaml'}]\n"
        'set: ["duration=0.3"]\naxes: [{field: actuator.delta, values: [0.0, 0.3]}]\n'
    )
    (tmp_path / "plain.yaml").write_text(text)
    first = run_sweep(tmp_path / "plain.yaml", tmp_path / "out", workers=1, heatmap=False)
    assert first.classes is None and "class" not in first.rows[0]
    (tmp_path / "classed.yaml").write_text(text + "classify: {tracks_below: 1.0}\n")
    second = run_sweep(tmp_path / "classed.yaml", tmp_path / "out", workers=1, heatmap=False)
    assert second.ran == 0 and second.skipped == 2  # the same runs: nothing rerun
    stored = read_results(tmp_path / "out" / RESULTS_FILE)
    assert [r["class"] for r in stored] == ["tracks", "tracks"]  # e < 1 m: a loose threshold
    assert [r["wall_s"] for r in stored] == [r["wall_s"] for r in first.rows]
    assert second.classes is not None and second.classes[0]["fractions"]["tracks"] == 1.0
    # A stricter threshold reclassifies the same rows, again without a rerun.
    (tmp_path / "strict.yaml").write_text(text + "classify: {tracks_below: 1.0e-12}\n")
    third = run_sweep(tmp_path / "strict.yaml", tmp_path / "out", workers=1, heatmap=False)
    assert third.ran == 0
    assert "tracks" not in [r["class"] for r in read_results(tmp_path / "out" / RESULTS_FILE)]
