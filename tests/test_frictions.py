"""The newcomer's frictions: each as a newcomer meets it, and what the command does now."""

from __future__ import annotations

import json

import numpy as np
from conftest import assert_one_line_error, satfault

from satfault_drake import bench, cli, files
from satfault_drake.compare import compare_logs


def test_list_shows_every_bundled_scenario_and_sweep_with_its_description():
    result = satfault("list")
    assert result.returncode == 0, result.stderr
    out = result.stdout
    scenarios, sweeps = out.split("sweeps:\n")
    for name in files.bundled_names():
        section = sweeps if name.startswith("sweep_") else scenarios
        (line,) = [ln for ln in section.splitlines() if ln.split()[:1] == [name]]
        assert len(line.split(maxsplit=1)) == 2, line  # a description follows the name


def test_bench_writes_under_runs_by_default_and_says_met_or_not_yet(tmp_path, monkeypatch, capsys):
    row_targets = [
        {"scenario": "ideal", "measure": "build [s]", "value": 0.1, "must": "<= 1",
         "aim": "<= 0.05", "met": True, "aim_met": False},
    ]  # fmt: skip

    def fake_run_bench(paths, **kwargs):
        return {"rows": [], "targets": row_targets, "import_s": 0.2, "repeats": 1,
                "machine": bench.machine()}  # fmt: skip

    monkeypatch.setattr(bench, "run_bench", fake_run_bench)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["bench", "--repeats", "1"]) == 0
    (report,) = (tmp_path / "runs").glob("*-bench.json")
    data = json.loads(report.read_text())
    assert data["command"] == "satfault bench --repeats 1" and data["machine"]["date"]
    table = capsys.readouterr().out
    assert "| build [s] | ideal | 0.1 | <= 1 | met | <= 0.05 | not yet |" in table
    assert "| yes |" not in table and "| no |" not in table


def test_a_sweep_file_names_bundled_scenarios_as_the_command_line_does(tmp_path):
    from satfault_drake.sweep import load_sweep

    (tmp_path / "s.yaml").write_text(
        "name: s\nscenarios: [ideal, fig3_proposed_sat_fault.yaml]\n"
        "axes:\n  - {field: actuator.delta, values: [0.0, 0.1]}\n"
    )
    sweep = load_sweep(tmp_path / "s.yaml")
    assert [s.name for s in sweep.scenarios] == ["ideal", "fig3_proposed_sat_fault"]
    (tmp_path / "bad.yaml").write_text(
        "name: s\nscenarios: [no_such_scenario]\naxes:\n  - {field: duration, values: [1]}\n"
    )
    result = satfault("sweep", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "o"))
    assert result.returncode == 2
    assert_one_line_error(result.stderr, "scenarios[0]", "nor a bundled scenario")
    assert not (tmp_path / "o").exists()


def test_run_given_a_sweep_file_says_to_use_sweep(tmp_path):
    result = satfault("run", "sweep_fault_severity", "--out", str(tmp_path / "o"))
    assert result.returncode == 2
    assert_one_line_error(result.stderr, "this is a sweep file", "satfault sweep")
    assert not (tmp_path / "o").exists()


def _log(v_scale: float, rel: float) -> dict[str, np.ndarray]:
    t = np.linspace(0, 1, 11)
    return {"t": t, "q": np.zeros((11, 2)), "V": v_scale * (1 + rel) * np.exp(-t)}


def test_compare_reads_v_relative_to_its_scale_by_default(tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    np.savez(a, **_log(1e36, 4.5e-12))
    np.savez(b, **_log(1e36, 0.0))
    # V at 1e36 differing by 4.5e-12 of itself: equal within --atol 1e-6, read relatively.
    ok = satfault("compare", str(a), str(b), "--atol", "1e-6")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    # The default --atol 0 stays an exact comparison, V included.
    assert satfault("compare", str(a), str(b)).returncode == 1
    # A relative difference above --atol still fails; an absolute V tolerance, if asked, is one.
    np.savez(a, **_log(1e36, 1e-5))
    assert satfault("compare", str(a), str(b), "--atol", "1e-6").returncode == 1
    absolute = satfault("compare", str(a), str(b), "--atol", "1e-6", "--atol-signal", "V=1e-6")
    assert absolute.returncode == 1
    # The library's own comparison (the goldens') keeps its absolute tolerances.
    assert not compare_logs(_log(1e36, 4.5e-12), _log(1e36, 0), 1e-6).passed


def test_the_quick_look_says_why_v_is_huge():
    from satfault_drake.plotting import fig_quick_look
    from satfault_drake.scenario import load_scenario
    from satfault_drake.simulate import run_simulation

    def notes(name):
        scenario = load_scenario(name, overrides={"duration": 0.3})
        log = run_simulation(scenario).log
        fig = fig_quick_look(log, scenario)
        texts = [t.get_text() for ax in fig.axes for t in ax.texts if "V reaches" in t.get_text()]
        return float(np.max(log["V"])), texts

    V, texts = notes("fig3_proposed_sat_fault")  # ξ winds up under saturation: e^(K‖ξ‖)
    assert V > 1e6 and len(texts) == 1 and "e^(K‖ξ‖) with K = 100" in texts[0]
    V, texts = notes("ideal")  # law (2): no ξ, a V of the run's own small scale
    assert V < 1e6 and texts == []
