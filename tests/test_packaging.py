"""The package stands alone: a wheel installed outside the checkout runs the README's commands.

The wheel is built and installed once per session, in a fresh venv in a temporary folder (it
takes a minute or two: pip installs Drake and the other dependencies from its cache), and every
command then runs from another temporary folder, far from the checkout.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT
from setuptools import find_packages

from satfault_drake import files

pytestmark = pytest.mark.xdist_group("wheel")


def test_every_package_is_listed_in_pyproject():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = set(find_packages(str(ROOT), include=["satfault_drake", "satfault_drake.*"]))
    assert set(config["packages"]) == found | {files.SCENARIOS_PACKAGE}
    assert config["package-dir"] == {files.SCENARIOS_PACKAGE: "diagrams"}


def test_the_bundled_scenarios_are_the_repository_diagrams():
    # In this (editable) install the bundled folder is the checkout's diagrams/ itself.
    assert files.bundled_dir().resolve() == (ROOT / "diagrams").resolve()
    assert "fig3_proposed_sat_fault" in files.bundled_names()
    assert files.bundled_names("sweep") == [
        "sweep_fault_severity",
        "sweep_iiwa14_monte_carlo",
        "sweep_touch_actuation",
        "sweep_touch_friction",
        "sweep_touch_mass",
        "sweep_touch_sensing",
    ]
    assert files.scenario_file("ideal") == files.bundled_dir() / "ideal.yaml"
    assert files.scenario_file("ideal.yaml") == files.bundled_dir() / "ideal.yaml"
    assert files.scenario_file("no_such_scenario") is None
    assert files.scenario_file("somewhere/ideal.yaml") is None


def _run(exe: Path, *args: object, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run(
        [str(exe), *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=timeout,
    )


@pytest.fixture(scope="session")
def wheel_install(tmp_path_factory) -> Path:
    """A fresh venv outside the checkout with the wheel of this checkout installed (not editable);
    returns its bin folder."""
    where = tmp_path_factory.mktemp("wheel")
    built = _run(
        Path(sys.executable), "-m", "pip", "wheel", "-q", "--no-deps", ROOT, "-w", where / "dist",
        cwd=where,
    )  # fmt: skip
    assert built.returncode == 0, built.stderr
    (wheel,) = (where / "dist").glob("satfault_drake-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "satfault_drake/scenarios/fig3_proposed_sat_fault.yaml" in names
    assert "satfault_drake/models/two_link.urdf" in names
    assert not [n for n in names if n.startswith(("tests/", "diagrams/", "notebooks/"))]
    # A venv without pip of its own (seeding one costs seconds): this process's pip installs the
    # wheel and its dependencies into it (pip --python).
    made = _run(Path(sys.executable), "-m", "venv", "--without-pip", where / "venv", cwd=where)
    assert made.returncode == 0, made.stderr
    bin_dir = where / "venv" / "bin"
    installed = _run(
        Path(sys.executable), "-m", "pip", "--python", bin_dir / "python", "install", "-q", wheel,
        cwd=where,
    )  # fmt: skip
    assert installed.returncode == 0, installed.stderr
    return bin_dir


def test_a_wheel_outside_the_checkout_runs_a_bundled_scenario_by_name(wheel_install, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = _run(
        wheel_install / "python", "-c", "import satfault_drake; print(satfault_drake.__file__)",
        cwd=elsewhere,
    )  # fmt: skip
    assert where.returncode == 0, where.stderr
    assert Path(where.stdout.strip()).is_relative_to(wheel_install.parent)  # not the checkout
    result = _run(
        wheel_install / "satfault", "run", "fig3_proposed_sat_fault", "--out", "r",
        "--set", "duration=1", cwd=elsewhere,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = json.loads((elsewhere / "r" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["t_end"] == 1.0
    assert sorted(p.name for p in (elsewhere / "r").iterdir()) == list(sorted(files.RUN_FILES))


def test_golden_outside_a_checkout_says_it_needs_one(wheel_install, tmp_path):
    result = _run(wheel_install / "satfault", "golden", "ideal", cwd=tmp_path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("satfault: error: --golden-dir")
    assert "needs a source checkout" in lines[0]
    assert list(tmp_path.iterdir()) == []


def test_the_readme_commands_work_from_a_wheel_outside_the_checkout(wheel_install, tmp_path):
    """The README's commands, from the installed wheel, in a folder far from the checkout
    (runs shortened with --set duration=...; figures from those runs with --from)."""
    here = tmp_path / "work"
    here.mkdir()

    def ok(*args: object, timeout: float = 600) -> str:
        result = _run(wheel_install / "satfault", *args, cwd=here, timeout=timeout)
        assert result.returncode == 0, (args, result.stderr)
        return result.stdout

    assert ok("--version").startswith("satfault ")
    ok("run", "fig3_proposed_sat_fault", "--out", "runs/fig3", "--set", "duration=1", "--quiet")
    ok("plot", "runs/fig3")
    assert (here / "runs/fig3/quick_look.png").stat().st_size > 20_000
    ok("diagram", "fig3_proposed_sat_fault", "--out", "runs/fig3.svg")
    assert "<svg" in (here / "runs/fig3.svg").read_text()
    ok("animate", "runs/fig3")
    assert (here / "runs/fig3/animation.html").stat().st_size > 100_000
    assert "EQUAL within tolerance" in ok("compare", "runs/fig3", "runs/fig3")
    for name in ("fig1_law6_saturation", "fig3_proposed_sat_fault", "ideal"):
        ok("run", name, "--out", f"runs/paper/{name}", "--set", "duration=0.3", "--quiet")
    for name in ("touch_law2_saturation", "touch_proposed_sat_fault"):
        ok("run", name, "--out", f"runs/paper/{name}", "--set", "duration=0.3", "--quiet")
    ok("figures", "--from", "runs/paper", "--out", "runs/figures")
    assert sorted(p.name for p in (here / "runs/figures").iterdir()) == [
        f"fig{k}.png" for k in range(1, 6)
    ]
    ok("figures", "--touch", "--from", "runs/paper", "--out", "runs/figures")
    assert (here / "runs/figures/fig7.png").is_file()
    table = ok("bench", "ideal", "--set", "duration=0.2", "--repeats", "1", "--out", "runs/b.json")
    assert "| ideal |" in table and json.loads((here / "runs/b.json").read_text())["rows"]
    (here / "mine.yaml").write_text(
        (ROOT / "diagrams" / "ideal.yaml").read_text().replace("duration: 30.0", "duration: 0.2")
    )
    (here / "sweep.yaml").write_text(
        "name: tiny\nscenarios: [mine.yaml]\n"
        "axes:\n  - {field: actuator.delta, values: [0.0, 0.2]}\nmetric: mean_e_tail\n"
    )
    ok("sweep", "sweep.yaml", "--out", "runs/sweep", "--workers", "1", "--quiet")
    assert (here / "runs/sweep/results.csv").read_text().count("\n") == 3
    ok("run", "two_link_identify_excitation", "--out", "runs/id", "--set", "duration=5", "--quiet")
    ok("identify", "runs/id", "--out", "runs/theta.json")
    assert len(json.loads((here / "runs/theta.json").read_text())["theta"]) == 4
    # Nothing was written outside the folder the commands ran in, nor in the checkout.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"]
