"""What a newcomer meets first: the version, `python -m`, the order of the checks, the API's
own words, and tools whose summaries agree with their tables."""

from __future__ import annotations

import importlib
import os
import re
import shutil
import subprocess
import sys
import tomllib

import numpy as np
import pytest
from conftest import ROOT, assert_one_line_error, satfault, scenario_path

import satfault_drake
from satfault_drake import golden, load_scenario, simulate
from satfault_drake.compare import compare_logs, format_report


def test_version_and_python_dash_m():
    for argv in (["-m", "satfault_drake", "--version"], ["-m", "satfault_drake.cli", "--version"]):
        result = subprocess.run([sys.executable, *argv], capture_output=True, text=True)
        assert result.returncode == 0, result.stderr
        assert result.stdout.strip() == f"satfault {satfault_drake.__version__}"
    assert satfault_drake.__version__[0].isdigit()
    result = subprocess.run(
        [sys.executable, "-m", "satfault_drake", "run", "no_such_scenario"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2
    assert_one_line_error(result.stderr, "no_such_scenario", "bundled")


def test_diagram_reports_a_missing_scenario_before_a_missing_dot(tmp_path):
    # With no program on PATH (so no `dot`), the missing input is still what is reported.
    env = {**os.environ, "PATH": str(tmp_path / "empty")}
    result = satfault("diagram", tmp_path / "nonexist.yaml", "--out", tmp_path / "x.svg", env=env)
    assert result.returncode == 2
    assert_one_line_error(result.stderr, "nonexist.yaml: no such scenario file")
    assert "dot" not in result.stderr.replace("nonexist", "")
    assert list(tmp_path.iterdir()) == []


def test_simulate_checks_its_destination_first_in_the_apis_words(tmp_path, monkeypatch):
    out = tmp_path / "run"
    out.mkdir()
    (out / "mine.txt").write_text("a user's file")
    # By name, as a newcomer would; Fig. 3, not the ideal law, whose first 0.05 s is stiff.
    scenario = load_scenario("fig3_proposed_sat_fault", overrides={"duration": 0.05})
    ran = []
    module = importlib.import_module("satfault_drake.simulate")
    monkeypatch.setattr(module, "run_simulation", lambda *a, **k: ran.append(1))
    with pytest.raises(FileExistsError, match=r"pass force=True to replace it") as info:
        simulate(scenario, out)
    assert "--force" not in str(info.value)
    assert ran == []  # refused before running
    assert (out / "mine.txt").read_text() == "a user's file"
    # force=True replaces only a previous run folder, never a folder holding a user's file.
    with pytest.raises(FileExistsError, match=r"'mine.txt', so force=True does not replace"):
        simulate(scenario, out, force=True)
    assert ran == [] and (out / "mine.txt").read_text() == "a user's file"
    monkeypatch.undo()
    run = tmp_path / "previous"
    simulate(scenario, run)
    result = simulate(scenario, run, force=True)
    assert result.summary["status"] == "completed"
    assert sorted(p.name for p in run.iterdir()) == ["log.npz", "scenario.yaml", "summary.json"]


def test_compare_summary_names_the_largest_deviation_as_the_table_does():
    t = np.arange(6) * 0.01
    a = {"t": t, "V": np.array([0.065, 0.0, 0.0, 0.0, 0.0, 6.556e36])}
    b = {"t": t, "V": np.zeros(6)}
    result = compare_logs(a, b, atol=0.0)
    report = format_report(result)
    row, summary = report.splitlines()[0], report.splitlines()[1]
    assert "max |A-B| = 6.556e+36" in row and "at t = 0.05 s" in row
    assert summary.startswith("worst: V: |A-B| = 6.556e+36")
    assert "at t = 0.05 s" in summary
    # With a tolerance the worst is still the largest relative deviation.
    result = compare_logs(a, b, atol=1.0)
    assert result.signals["V"].time == pytest.approx(0.05)


def test_golden_update_leaves_an_unchanged_golden_untouched(tmp_path, capsys):
    diagrams, goldens = tmp_path / "diagrams", tmp_path / "golden"
    diagrams.mkdir()
    # Fig. 3 rather than the ideal law: the checks are on the golden files, and the ideal run's
    # first half second is stiff (2 s of CPU against 0.3 s, three runs).
    name = "fig3_proposed_sat_fault"
    text = scenario_path(name).read_text().replace("duration: 30.0", "duration: 0.5")
    (diagrams / f"{name}.yaml").write_text(text)
    assert golden.update_goldens([name], diagrams, goldens) == {name: "new"}
    path = goldens / f"{name}.npz"
    before, stamp = path.read_bytes(), path.stat().st_mtime_ns
    changes = golden.update_goldens([name], diagrams, goldens)
    assert changes[name].startswith("unchanged")
    assert path.read_bytes() == before and path.stat().st_mtime_ns == stamp
    assert "unchanged (within tolerance; kept)" in capsys.readouterr().out
    # A real change is rewritten.
    (diagrams / f"{name}.yaml").write_text(text.replace("K_s: [5.0, 5.0]", "K_s: [6.0, 6.0]"))
    assert golden.update_goldens([name], diagrams, goldens)[name].startswith("CHANGED")
    assert path.read_bytes() != before
    # A new duration (another time grid) is a change too, not an error.
    (diagrams / f"{name}.yaml").write_text(text.replace("duration: 0.5", "duration: 0.3"))
    change = golden.update_goldens([name], diagrams, goldens)[name]
    assert change.startswith("CHANGED") and "different time grids" in change
    assert len(golden.load_golden(name, goldens)["t"]) == 4  # 0, 0.1, 0.2, 0.3 s


def test_golden_checks_the_runs_on_another_backend(tmp_path):
    from satfault_drake.cli.golden import GOLDEN_BACKENDS
    from satfault_drake.systems.backends import BACKENDS

    assert GOLDEN_BACKENDS == tuple(BACKENDS)
    diagrams, goldens = tmp_path / "diagrams", tmp_path / "golden"
    diagrams.mkdir()
    name = "fig3_proposed_sat_fault"
    text = scenario_path(name).read_text().replace("duration: 30.0", "duration: 0.5")
    (diagrams / f"{name}.yaml").write_text(text)
    golden.update_goldens([name], diagrams, goldens)
    where = ["--diagrams", diagrams, "--golden-dir", goldens]
    checked = satfault("golden", name, "--backend", "compiled", *where)
    assert checked.returncode == 0, checked.stderr
    assert checked.stdout == f"{name}: matches its golden (backend compiled)\n"
    # A backend the machine cannot run (compiled with no C compiler): said, not failed.
    no_cc = {**os.environ, "CC": str(tmp_path / "no-such-compiler")}
    refused = satfault("golden", name, "--backend", "compiled", *where, env=no_cc)
    assert refused.returncode == 0, refused.stderr
    assert refused.stdout.startswith(
        f"{name}: not run on backend compiled: backend: 'compiled' is not allowed"
    )
    # Against a golden of other gains, the compiled run differs: exit 1, the report.
    (diagrams / f"{name}.yaml").write_text(text.replace("K_s: [5.0, 5.0]", "K_s: [6.0, 6.0]"))
    differs = satfault("golden", name, "--backend", "compiled", *where)
    assert differs.returncode == 1
    assert f"{name}: DIFFERS from its golden (backend compiled)" in differs.stdout
    # --update makes the goldens with each scenario's own backend only.
    before = (goldens / f"{name}.npz").read_bytes()
    update = satfault("golden", name, "--update", "--backend", "fused", *where)
    assert update.returncode == 2
    assert_one_line_error(update.stderr, "--backend: only for checking")
    assert (goldens / f"{name}.npz").read_bytes() == before


def _fake_programs(folder, names):
    """Programs on a PATH of their own: each logs its arguments to folder/calls and exits 0."""
    folder.mkdir()
    for name in names:
        script = folder / name
        script.write_text(f'#!/bin/sh\necho "{name} $*" >> "{folder}/calls"\n')
        script.chmod(0o755)
    for tool in ("bash", "dirname", "id", "sh"):  # what the script itself runs
        (folder / tool).symlink_to(shutil.which(tool))
    return folder


def test_the_readme_test_command_provisions_what_the_tests_need(tmp_path):
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Run the tests", 1)[1].split("```bash\n", 1)[1].split("```")[0]
    assert section.strip() == "bash .ci/test"
    # CI runs the README's two commands as the README writes them, read from it.
    ci = (ROOT / ".ci" / "run").read_text()
    function = ci[
        ci.index("readme_command() {") : ci.index("\n}\n", ci.index("readme_command")) + 2
    ]
    for heading in ("Set up and run the paper's main scenario", "Run the tests"):
        assert f'readme_command "{heading}"' in ci
        block = readme.split(f"## {heading}", 1)[1].split("```bash\n", 1)[1].split("```")[0]
        read = subprocess.run(
            ["bash", "-c", f'{function}\nreadme_command "$1"', "_", heading],
            cwd=ROOT, capture_output=True, text=True, check=True,
        )  # fmt: skip
        assert read.stdout == block
    # On a machine with neither dot nor Chromium, it installs both, then runs pytest.
    bin_dir = _fake_programs(tmp_path / "bin", ["apt-get", "python"])
    env = {"PATH": str(bin_dir), "PYTHON": str(bin_dir / "python"), "HOME": str(tmp_path)}
    result = subprocess.run(
        ["bash", ".ci/test", "-q", "tests/test_x.py"],
        cwd=ROOT, env=env, capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    calls = (bin_dir / "calls").read_text().splitlines()
    assert calls[0] == "apt-get update -qq" or calls[0].startswith("apt-get update")
    assert calls[1].startswith("apt-get install") and calls[1].endswith("graphviz chromium")
    assert calls[2] == "python -"  # the suite's expected time, from docs/bench/suite.json
    assert calls[3] == "python -m pytest -q tests/test_x.py"
    # Where nothing can install them, it says what is missing and runs nothing.
    (bin_dir / "apt-get").unlink()
    (bin_dir / "calls").unlink()
    result = subprocess.run(["bash", ".ci/test"], cwd=ROOT, env=env, capture_output=True, text=True)
    assert result.returncode == 2
    assert "install Graphviz (dot) and Chromium" in result.stderr
    assert not (bin_dir / "calls").exists()


def test_set_speaks_the_sweeps_language(tmp_path):
    s = load_scenario(
        "fig3_proposed_sat_fault",
        overrides={"actuator.u_max[1]": 10, "actuator.delta": 0.1, "controller.gains.K_s": 6},
    )
    assert s.actuator.u_max == [25.0, 10.0]
    assert s.actuator.delta == [0.1, 0.1] and s.controller.gains.K_s == [6.0, 6.0]
    three = load_scenario("three_link_proposed_sat_fault", overrides={"actuator.u_max": 20})
    assert three.actuator.u_max == [20.0, 20.0, 20.0]  # as long as the file's list
    out = tmp_path / "r"
    result = satfault(
        "run", "fig3_proposed_sat_fault", "--set", "actuator.u_max[1]=10",
        "--set", "actuator.delta=0.1", "--set", "duration=0.05", "--out", out, "--quiet",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    resolved = load_scenario(out / "scenario.yaml")
    assert resolved.actuator.u_max == [25.0, 10.0] and resolved.actuator.delta == [0.1, 0.1]
    for bad, needle in (
        ("actuator.u_max[2]=1", "actuator.u_max[2]: 1 is not allowed; actuator.u_max has 2"),
        ("duration[0]=1", "duration[0]: 1 is not allowed; duration is not a list field"),
    ):
        result = satfault("run", "ideal", "--set", bad, "--out", tmp_path / "no")
        assert result.returncode == 2
        assert_one_line_error(result.stderr, needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_bench_is_quick_by_default_full_on_demand_and_says_where_it_is(
    tmp_path, monkeypatch, capsys
):
    from satfault_drake import bench, cli

    seen = {}

    def fake_run_bench(paths, *, repeats, overrides, scipy, progress, variants):
        seen.update(
            names=[p.stem for p in paths], repeats=repeats, overrides=overrides, variants=variants
        )
        progress("ideal: Drake run 1/3")
        return {"rows": [], "targets": [], "import_s": 0.2, "repeats": repeats,
                "machine": {"load_average": [1.0, 1.0, 1.0], "cpus": 2}}  # fmt: skip

    monkeypatch.setattr(bench, "run_bench", fake_run_bench)
    assert cli.main(["bench", "--out", str(tmp_path / "quick.json")]) == 0
    assert seen["names"] == list(bench.QUICK_SCENARIOS)
    assert "fig1_law6_saturation" not in seen["names"]
    assert seen["repeats"] == 3 and seen["overrides"] == {"duration": 5.0}
    assert seen["variants"] == bench.VARIANTS  # the bundled scenarios' backend variants too
    # Progress reaches stderr also when it is not a terminal (here: captured).
    assert "satfault bench: ideal: Drake run 1/3" in capsys.readouterr().err
    assert cli.main(["bench", "--full", "--out", str(tmp_path / "full.json")]) == 0
    assert seen["names"] == list(bench.PAPER_SCENARIOS) and seen["repeats"] == 5
    assert seen["overrides"] == {}
    assert cli.main(["bench", "--set", "duration=2", "--out", str(tmp_path / "q2.json")]) == 0
    assert seen["overrides"] == {"duration": 2}  # the user's --set wins


def test_bench_table_is_valid_markdown():
    from satfault_drake.bench import format_table

    row = {
        "scenario": "ideal", "drake_wall_s": 1.0, "build_s": 0.01, "derivative_evaluations": 10,
        "us_per_evaluation": 80.0, "callbacks_per_evaluation": 0.0, "time_model": "continuous",
        "drake_max_dq": 1e-8, "realtime_factor": 10.0, "ratio_drake_over_scipy": 2.0,
        "scipy": {"reached": True, "rtol": 1e-8, "max_dq": 9e-9, "wall_s": 0.5},
    }  # fmt: skip
    report = {"rows": [row], "targets": [], "import_s": 0.2, "repeats": 1,
              "machine": {"load_average": [1.0, 1.0, 1.0], "cpus": 2}}  # fmt: skip
    header, rule, body = format_table(report).splitlines()[2:5]

    def cells(line):  # Markdown splits a row at every pipe not escaped with a backslash
        return [c for c in re.split(r"(?<!\\)\|", line)[1:-1]]

    assert len(cells(header)) == len(cells(rule)) == len(cells(body)) == 12
    assert "max\\|Δq\\|" in header


def test_the_notebooks_have_an_install_extra_and_a_readme_line():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    assert any(d.startswith("jupyterlab") for d in extras["notebooks"])
    assert any(d.startswith("ipykernel") for d in extras["notebooks"])
    readme = (ROOT / "README.md").read_text()
    assert ".venv/bin/pip install -e '.[notebooks]' && .venv/bin/jupyter lab notebooks" in readme


def test_default_outputs_go_under_the_ignored_runs_folder():
    assert "runs/" in (ROOT / ".gitignore").read_text().splitlines()
    from satfault_drake import cli

    args = cli.make_parser().parse_args(["figures"])
    assert args.out == os.path.join("runs", "figures")


# A Python that cannot import Drake: its import is interrupted, as by a Ctrl-C while it loads.
_NO_DRAKE = """
import builtins, sys
real = builtins.__import__
def interrupted(name, *args, **kwargs):
    if name.startswith("pydrake"):
        raise KeyboardInterrupt
    return real(name, *args, **kwargs)
builtins.__import__ = interrupted
from satfault_drake.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_ctrl_c_while_drake_loads_is_one_line_and_version_needs_no_drake(tmp_path):
    def no_drake(*args):
        return subprocess.run(
            [sys.executable, "-c", _NO_DRAKE, *map(str, args)], capture_output=True, text=True
        )

    result = no_drake("run", "ideal", "--out", tmp_path / "r")
    assert result.returncode == 3, result.stderr
    assert result.stderr == "satfault: interrupted\n"
    assert list(tmp_path.iterdir()) == []
    version = no_drake("--version")
    assert version.returncode == 0, version.stderr
    assert version.stdout == f"satfault {satfault_drake.__version__}\n"
    assert no_drake("run", "--help").returncode == 0


def test_the_package_exports_resolve_on_first_use():
    assert set(satfault_drake.__all__) == {*satfault_drake._EXPORTS, "__version__"}
    for name in satfault_drake._EXPORTS:
        assert getattr(satfault_drake, name).__name__ == name
    importlib.import_module("satfault_drake.simulate")  # the submodule of the same name
    assert callable(satfault_drake.simulate) and satfault_drake.simulate is simulate
