"""`satfault compare`, `figures`, `plot` and `diagram`; the compare library; the committed SVGs.

Runs here are short (2 s simulated, fixed 1 ms steps), made once per module by `satfault run`.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import DIAGRAMS, ROOT, assert_one_line_error, satfault, scenario_path

from satfault_drake import cli, files, golden, load_log, load_scenario
from satfault_drake.cli import main
from satfault_drake.compare import LogMismatchError, compare_logs, format_report
from satfault_drake.files import write_all_atomic
from satfault_drake.plotting import (
    block_diagram_dot,
    render_svg,
    source_digest,
    svg_graphviz_version,
    svg_source_digest,
)

PAPER = ("fig1_law6_saturation", "fig3_proposed_sat_fault", "ideal")
FAST = [
    "--set", "duration=2",
    "--set", "simulator.use_error_control=false",
    "--set", "simulator.max_step_size=0.001",
]  # fmt: skip
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
HAVE_DOT = shutil.which("dot") is not None
NO_DOT = "graphviz `dot` is not installed (apt-get install graphviz; .ci/test installs it)"


def require_dot() -> None:
    """The rendering tests fail, not skip, without Graphviz: CI installs it."""
    if not HAVE_DOT:
        pytest.fail(NO_DOT)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """RUNS/<name>/ for the three paper scenarios, 2 s each, run in parallel by `satfault run`."""
    root = tmp_path_factory.mktemp("runs")
    procs = {
        name: subprocess.Popen(
            [sys.executable, "-m", "satfault_drake.cli", "run", str(scenario_path(name)),
             "--out", str(root / name), "--quiet", *FAST],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        for name in PAPER
    }  # fmt: skip
    for name, proc in procs.items():
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, (name, err)
    return root


def write_log(folder: Path, log: dict) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    np.savez(folder / "log.npz", **log)
    return folder


# --------------------------------------------------------------------------------------------
# compare: the library


def small_log(n=5):
    t = np.arange(n) * 0.1
    return {"t": t, "q": np.column_stack([t, 2 * t]), "V": 1.0 + t}


def test_compare_logs_equal_and_located_deviation():
    a, b = small_log(), small_log()
    result = compare_logs(a, b, 0.0)
    assert result.passed and result.worst.ratio == 0.0
    b["q"] = b["q"].copy()
    b["q"][3, 1] += 0.5
    result = compare_logs(a, b, {"q": 0.1, "V": 0.0})
    q = result.signals["q"]
    assert not q.passed and not result.passed
    assert q.max_abs == pytest.approx(0.5) and q.ratio == pytest.approx(5.0)
    assert (q.row, q.col, q.index) == (3, 1, (3, 1))
    assert q.time == pytest.approx(0.3)
    assert result.worst.name == "q" and result.failed == ["q"]
    assert result.signals["V"].passed
    report = format_report(result)
    assert "FAIL q" in report and "worst: q" in report and "t = 0.3 s" in report
    assert "DIFFERENT" in report
    assert compare_logs(a, b, 0.6).passed
    assert compare_logs(a, b, {"q": 0.6}).passed  # other signals default to 0 and are equal


def test_compare_logs_relative_tolerance_and_worst_ratio():
    a, b = small_log(), small_log()
    b["V"] = b["V"] * (1 + 1e-6)  # relative 1e-6
    b["q"] = b["q"] + 1e-9
    result = compare_logs(a, b, 1e-12, rtol=1e-5)
    assert not result.passed
    assert result.failed == ["q"]  # q's 1e-9 exceeds 1e-12 + 1e-5 |q| at q = 0
    assert result.worst.name == "q"
    assert compare_logs(a, b, 1e-8, rtol=1e-5).passed


def test_compare_logs_non_finite_values():
    a, b = small_log(), small_log()
    for log in (a, b):
        log["V"] = log["V"].copy()
        log["V"][1], log["V"][2] = np.nan, np.inf
    assert compare_logs(a, b, 0.0).passed  # the same nan and inf at the same places
    b["V"][2] = -np.inf
    result = compare_logs(a, b, 1e9)
    V = result.signals["V"]
    assert not V.passed and V.ratio == np.inf and V.row == 2 and V.nonfinite_mismatches == 1
    b["V"][2] = np.inf
    b["V"][4] = np.nan  # a number against nan
    V = compare_logs(a, b, 1e9).signals["V"]
    assert not V.passed and V.row == 4
    assert "non-finite" in format_report(compare_logs(a, b, 1e9))


def test_compare_logs_refuses_what_cannot_be_compared():
    a = small_log()
    with pytest.raises(LogMismatchError, match="different time grids: A has 5 samples, B has 4"):
        compare_logs(a, small_log(4), 0.0)
    shifted = small_log()
    shifted["t"] = shifted["t"] + 1e-6
    with pytest.raises(LogMismatchError, match="sample 0"):
        compare_logs(a, shifted, 0.0)
    wide = small_log()
    wide["q"] = np.zeros((5, 3))
    with pytest.raises(LogMismatchError, match=r"signal q: shape \(5, 2\) in A, \(5, 3\) in B"):
        compare_logs(a, wide, 0.0)
    fewer = small_log()
    del fewer["V"]
    with pytest.raises(LogMismatchError, match="only in A: V"):
        compare_logs(a, fewer, 0.0)
    with pytest.raises(LogMismatchError, match="unknown signal"):
        compare_logs(a, small_log(), {"qq": 1.0})
    with pytest.raises(LogMismatchError, match="must be finite and >= 0"):
        compare_logs(a, small_log(), -1.0)


# --------------------------------------------------------------------------------------------
# compare: the command


def test_compare_command_equal_perturbed_and_mismatched(runs, tmp_path):
    ideal = runs / "ideal"
    same = satfault("compare", ideal, ideal / "log.npz")
    assert same.returncode == 0, same.stderr
    assert "EQUAL" in same.stdout and same.stdout.count("\nok ") >= 11

    log = load_log(ideal)
    log["theta_hat"] = log["theta_hat"].copy()
    log["theta_hat"][37, 2] += 1e-3
    perturbed = write_log(tmp_path / "perturbed", log)
    diff = satfault("compare", perturbed, ideal, "--atol", "1e-6")
    assert diff.returncode == 1, diff.stderr
    assert "FAIL theta_hat" in diff.stdout
    worst = next(line for line in diff.stdout.splitlines() if line.startswith("worst:"))
    assert "theta_hat" in worst and "t = 0.37 s" in worst and "[37, 2]" in worst
    ok = satfault("compare", perturbed, ideal, "--atol", "1e-6", "--atol-signal", "theta_hat=2e-3")
    assert ok.returncode == 0, ok.stdout

    short = {k: v[:-1] for k, v in load_log(ideal).items()}
    mismatched = write_log(tmp_path / "short", short)
    bad = satfault("compare", mismatched, ideal)
    assert bad.returncode == 2 and bad.stdout == ""
    assert_one_line_error(bad.stderr, "different time grids")


def test_compare_command_bad_input(runs, tmp_path, capsys):
    ideal = str(runs / "ideal")
    cases = {
        (str(tmp_path / "nowhere"), ideal): "no such run folder or log file",
        (str(tmp_path), ideal): "no log.npz in this folder",
        (ideal, ideal, "--atol-signal", "q"): "expected NAME=X",
        (ideal, ideal, "--atol-signal", "nonsense=1"): "unknown signal(s) nonsense",
        (ideal, ideal, "--atol", "-1"): "--atol",
        (ideal,): "required",
    }
    (tmp_path / "junk.npz").write_text("not an npz")
    cases[(str(tmp_path / "junk.npz"), ideal)] = "not a readable log.npz"
    for args, needle in cases.items():
        assert main(["compare", *args]) == 2, args
        captured = capsys.readouterr()
        assert captured.out == ""
        assert_one_line_error(captured.err, needle)


# --------------------------------------------------------------------------------------------
# figures and plot


def assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert data.startswith(PNG_MAGIC), path
    assert len(data) > 20_000, path  # drawn, not blank


def test_figures_from_prepared_runs(runs, tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["figures", "--from", str(runs), "--out", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    names = [f"fig{k}.png" for k in range(1, 6)]
    assert sorted(p.name for p in out.iterdir()) == names
    assert printed == [str(out / n) for n in names]
    for name in names:
        assert_png(out / name)
    before = {n: (out / n).read_bytes() for n in names}
    assert main(["figures", "--from", str(runs), "--out", str(out)]) == 2
    assert_one_line_error(capsys.readouterr().err, "already exist", "--force")
    assert {n: (out / n).read_bytes() for n in names} == before
    assert main(["figures", "--from", str(runs), "--out", str(out), "--force"]) == 0


def test_figures_refuse_missing_runs_without_writing(runs, tmp_path, capsys):
    partial = tmp_path / "partial"
    shutil.copytree(runs / "ideal", partial / "ideal")
    out = tmp_path / "figs"
    assert main(["figures", "--from", str(partial), "--out", str(out)]) == 2
    assert_one_line_error(capsys.readouterr().err, "fig1_law6_saturation")
    assert not out.exists()
    assert main(["figures", "--from", str(tmp_path / "nowhere"), "--out", str(out)]) == 2
    assert_one_line_error(capsys.readouterr().err, "no such folder")
    assert not out.exists()


def test_figures_runs_the_bundled_scenarios(tmp_path, monkeypatch, capsys):
    """Without --from, figures runs the bundled scenarios (here: short ones in their place)."""
    fake = tmp_path / "bundled"
    fake.mkdir()
    for name in PAPER:
        text = scenario_path(name).read_text()
        text = text.replace("duration: 30.0", "duration: 0.3")
        text = text.replace("use_error_control: true", "use_error_control: false")
        text = text.replace("max_step_size: 0.01", "max_step_size: 0.001")
        (fake / f"{name}.yaml").write_text(text)
    monkeypatch.setattr(files, "bundled_dir", lambda: fake)
    out, saved = tmp_path / "figs", tmp_path / "saved"
    assert main(["figures", "--out", str(out), "--save-runs", str(saved)]) == 0
    assert len(list(out.glob("fig*.png"))) == 5
    assert sorted(p.name for p in saved.iterdir()) == sorted(PAPER)
    assert load_log(saved / "ideal")["t"][-1] == pytest.approx(0.3)
    capsys.readouterr()
    # No scenario files: a clear error before anything is written.
    shutil.rmtree(fake)
    assert main(["figures", "--out", str(tmp_path / "other")]) == 2
    assert_one_line_error(capsys.readouterr().err, "scenario files are not found", "--from")
    assert not (tmp_path / "other").exists()


def test_plot_writes_the_quick_look(runs, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(runs / "fig3_proposed_sat_fault", run)
    result = satfault("plot", run)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(run / "quick_look.png")
    assert_png(run / "quick_look.png")
    before = (run / "quick_look.png").read_bytes()
    assert main(["plot", str(run)]) == 2
    assert_one_line_error(capsys.readouterr().err, "quick_look.png", "--force")
    assert (run / "quick_look.png").read_bytes() == before
    custom = tmp_path / "look.pdf"
    assert main(["plot", str(run / "log.npz"), "--out", str(custom)]) == 0
    assert custom.read_bytes().startswith(b"%PDF")
    assert main(["plot", str(run), "--out", str(custom), "--force"]) == 0


def test_plot_bad_input_leaves_nothing(runs, tmp_path, capsys):
    no_scenario = tmp_path / "bare"
    write_log(no_scenario, load_log(runs / "ideal"))
    assert main(["plot", str(no_scenario)]) == 2
    assert_one_line_error(capsys.readouterr().err, "no scenario.yaml")
    assert main(["plot", str(runs / "ideal"), "--out", str(tmp_path / "x.gif")]) == 2
    assert_one_line_error(capsys.readouterr().err, "unknown image type")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bare"]
    assert sorted(p.name for p in no_scenario.iterdir()) == ["log.npz"]


def test_outputs_are_all_or_nothing(tmp_path):
    def fails(f):
        f.write(b"half")
        raise RuntimeError("disk full")

    target = tmp_path / "new" / "deeper"
    with pytest.raises(RuntimeError):
        write_all_atomic({target / "a.png": b"ok", target / "b.png": fails})
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------------
# diagram


def test_diagram_writes_an_svg_with_the_blocks(tmp_path, capsys):
    require_dot()
    out = tmp_path / "fig3.svg"
    result = satfault("diagram", scenario_path("fig3_proposed_sat_fault"), "--out", out)
    assert result.returncode == 0, result.stderr
    svg = out.read_text()
    assert svg.startswith("<?xml") and "</svg>" in svg
    for block in (
        "controller",
        "bumpless_transfer_filter",
        "fault_estimator",
        "fault_compensation",
        "parameter_estimator",
        "actuator",
        "plant",
    ):
        assert f"name={block}" in svg, block  # fmt: skip
    assert main(["diagram", str(scenario_path("fig3_proposed_sat_fault")), "--out", str(out)]) == 2
    assert_one_line_error(capsys.readouterr().err, "--force")
    assert out.read_text() == svg
    forced = satfault("diagram", scenario_path("fig3_proposed_sat_fault"), "--out", out, "--force")
    assert forced.returncode == 0
    assert out.read_text() == svg  # deterministic across processes


def test_diagram_without_graphviz_names_dot(tmp_path):
    empty = tmp_path / "bin"
    empty.mkdir()
    out = tmp_path / "d.svg"
    result = satfault("diagram", scenario_path("ideal"), "--out", out, env={"PATH": str(empty)})
    assert result.returncode == 2
    assert_one_line_error(result.stderr, "'dot'", "Graphviz")
    assert not out.exists()


def test_diagram_bad_input(tmp_path, capsys):
    assert main(["diagram", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "d.svg")]) == 2
    assert_one_line_error(capsys.readouterr().err, "no such scenario file")
    assert main(["diagram", str(scenario_path("ideal")), "--out", str(tmp_path / "d.png")]) == 2
    assert_one_line_error(capsys.readouterr().err, ".svg")
    assert main(["diagram", str(scenario_path("ideal"))]) == 2
    assert_one_line_error(capsys.readouterr().err, "--out")
    assert list(tmp_path.iterdir()) == []


def test_graphviz_text_is_reproducible_in_process():
    scenario = load_scenario(scenario_path("fig3_proposed_sat_fault"))
    first = block_diagram_dot(scenario)
    block_diagram_dot(load_scenario(scenario_path("ideal")))  # more systems, other ids
    assert block_diagram_dot(scenario) == first
    assert "digraph _0 {" in first


# The scenario files (diagrams/sweep*.yaml are sweep definitions, not scenarios).
SCENARIO_FILES = [DIAGRAMS / f"{name}.yaml" for name in golden.scenario_names(DIAGRAMS)]


@pytest.mark.parametrize("yaml_path", SCENARIO_FILES, ids=[p.stem for p in SCENARIO_FILES])
def test_committed_diagram_svg_is_current(yaml_path):
    svg_path = yaml_path.with_suffix(".svg")
    rel = svg_path.relative_to(ROOT)
    fix = f"regenerate it: satfault diagram {yaml_path.relative_to(ROOT)} --out {rel} --force"
    assert svg_path.is_file(), f"{rel} is missing; {fix}"
    committed = svg_path.read_bytes()
    source = block_diagram_dot(load_scenario(yaml_path))
    assert svg_source_digest(committed) == source_digest(source), (
        f"{rel} is stale (the diagram of {yaml_path.name} changed); {fix}"
    )
    require_dot()
    fresh = render_svg(source)
    if svg_graphviz_version(fresh) != svg_graphviz_version(committed):
        return  # same diagram, another graphviz: layouts may differ, that is not staleness
    assert fresh == committed, f"{rel} is stale (it differs from a fresh rendering); {fix}"


# --------------------------------------------------------------------------------------------
# help


def test_every_help_lists_its_options_with_an_example(capsys):
    parser = cli.make_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) >= {"run", "compare", "figures", "plot", "diagram"}
    assert main(["--help"]) == 0
    assert "example" in capsys.readouterr().out
    for name, subparser in sub.choices.items():
        assert main([name, "--help"]) == 0
        text = capsys.readouterr().out
        assert "example" in text, name
        for action in subparser._actions:
            for option in action.option_strings:
                assert option in text, (name, option)
    result = satfault("compare", "--help")
    assert result.returncode == 0 and "example" in result.stdout


def test_usage_errors_are_one_line(capsys):
    assert main(["nonsense"]) == 2
    assert_one_line_error(capsys.readouterr().err, "invalid choice")
    result = satfault("figures", "--from", "a", "--save-runs", "b")
    assert result.returncode == 2
    assert_one_line_error(result.stderr, "not allowed with")


def test_figures_set_is_refused_with_from_and_writes_nothing(tmp_path, capsys):
    # --set changes the runs the figures make; --from reads runs already made.
    out = tmp_path / "figures"
    argv = ["figures", "--from", str(tmp_path), "--set", "duration=1", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == (
        "satfault: error: --set: not allowed with --from; it changes the runs --from reads\n"
    )
    assert not out.exists()
