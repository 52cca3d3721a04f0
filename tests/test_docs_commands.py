"""Every `satfault` command the README and the docs pages show, run as shown.

Each page's commands run in the page's order, in a folder of the page's own (holding a copy of
the scenario files, for the commands that name `diagrams/...`, and of tests/golden, for
`satfault golden --update`), each shortened only by what leaves its meaning as it is:

- a command that runs simulations gets ``--set duration=SHORT`` appended (after any --set it
  shows: the last one wins). A run whose log a later command of its page identifies gets the
  shortest excitation the identification accepts (IDENTIFY_DURATION) instead;
- ``satfault bench`` gets ``--repeats 1`` too (one timing per row instead of the median of
  three or five; ``--realtime`` times one run per row already);
- ``satfault device ... &`` and the ``satfault control`` after it run paired, both started, on a
  loopback LCM URL, port and channels of this test's own (``--lcm`` and --set of the channel
  names, and tests/test_device.py's status timeout for a loaded machine), each stopped by its
  PID past a time limit.

- a sweep of random points (``mode: random``) gets ``--samples 2`` (its first two points: the
  study's start), and a sweep that classifies its runs the shortest duration whose tail window
  a class accepts (CLASSIFY_DURATION).

Each page is a test of its own (the pages' commands are independent), so the pages run on
every worker in parallel.

Every command must exit 0 and write its ``--out`` (and ``--save-runs``) target. The checkout's
scenario files and goldens are hashed before and after: nothing a command does writes to them.
The commands' CPU times are printed (``-s``). The pages' other commands (pip, jupyter,
sphinx-build, bash .ci/test) are not `satfault` commands: the wheel's install runs in
tests/test_packaging.py, the docs' build in tests/test_docs.py, the suite is this one.
"""

from __future__ import annotations

import hashlib
import os
import re
import resource
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import DIAGRAMS, ROOT

DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]
GOLDEN = ROOT / "tests" / "golden"
# The simulated time of each shortened run [s]: the first samples of every scenario, the
# controller's start-up included.
SHORT = 0.1
# An excitation run a page identifies: long enough that the identification accepts its log
# with a margin (its excitation condition well under --max-condition); a fraction of a second
# does not excite every parameter, and is refused.
IDENTIFY_DURATION = 2.0
# A classifying sweep's runs: a class needs 4 log samples in the tail window (its last third).
CLASSIFY_DURATION = 0.2
SIMULATES = {"run", "figures", "sweep", "golden", "bench", "device", "control"}
# The longest one command may take (startup, its runs, its output) [s].
LIMIT = 600.0


def page_commands(path: Path) -> list[tuple[list[str], bool]]:
    """Every `satfault ...` command of a page's bash blocks, in order: its arguments and
    whether it is started in the background (``&``)."""
    text = path.read_text(encoding="utf-8")
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        for line in block.splitlines():
            for part in line.split("&&"):
                words = shlex.split(part, comments=True)
                background = words[-1:] == ["&"]
                words = words[:-1] if background else words
                if words and words[0].split("/")[-1] == "satfault":
                    commands.append((words[1:], background))
    return commands


def tree_digest(folder: Path) -> str:
    """A digest of every file's path and bytes under ``folder`` (Python's caches apart)."""
    digest = hashlib.sha256()
    for path in sorted(
        p for p in folder.rglob("*") if p.is_file() and "__pycache__" not in p.parts
    ):
        digest.update(str(path.relative_to(folder)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


class Bus:
    """This test's LCM bus on loopback: a URL, a port and channel names of its own."""

    def __init__(self) -> None:
        worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
        port = 7860 + int(worker[2:] or 0)  # (the channel names are this test's own too)
        tag = f"DOCS_{os.getpid()}"
        self.args = [
            "--lcm", f"udpm://239.255.76.67:{port}?ttl=0",
            "--set", f"device.status_channel={tag}_STATUS",
            "--set", f"device.command_channel={tag}_COMMAND",
            # a loaded machine may pause a process for a while (as tests/test_device.py)
            "--set", "device.status_timeout_periods=1000",
        ]  # fmt: skip


def shortened(words: list[str], later: list[list[str]], bus: Bus) -> list[str]:
    """The command as shown, with what shortens it appended (see the module's docstring)."""
    command, extra = words[0], []
    if command in SIMULATES:
        duration = SHORT
        out = words[words.index("--out") + 1] if "--out" in words else None
        identified = [w for w in later if w[:1] == ["identify"]]
        if command == "run" and any(
            a == out or a.startswith(f"{out}/") for w in identified for a in w
        ):
            duration = IDENTIFY_DURATION
        if command == "sweep" and _sweep_of(words).config.classify is not None:
            duration = CLASSIFY_DURATION
        extra += ["--set", f"duration={duration:g}"]
    if command == "sweep" and _sweep_of(words).config.mode == "random":
        extra += ["--samples", "2"]
    if command == "bench" and "--realtime" not in words:  # (--realtime: one run per row)
        extra += ["--repeats", "1"]
    if command in ("device", "control"):
        extra = [*bus.args, *extra]
    return [*words, *extra]


def _sweep_of(words: list[str]):  # noqa: ANN202
    """The sweep a `satfault sweep` command names (its file, or a bundled sweep's name)."""
    from satfault_drake.sweep import load_sweep

    name = words[1]
    return load_sweep(DIAGRAMS / name if (DIAGRAMS / name).is_file() else name)


def start(words: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "satfault_drake.cli", *words],
        cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def finish(process: subprocess.Popen, words: list[str]) -> str:
    """Waits for the process, killed by its PID past LIMIT; asserts it exited 0."""
    try:
        _, err = process.communicate(timeout=LIMIT)
    except subprocess.TimeoutExpired:
        os.kill(process.pid, signal.SIGKILL)
        _, err = process.communicate(timeout=10)
        pytest.fail(f"{shlex.join(words)}: still running after {LIMIT:g} s: {err[-2000:]}")
    assert process.returncode == 0, (words, err[-4000:])
    return err


def assert_outputs(words: list[str], cwd: Path, before: set[Path]) -> None:
    """Each --out and --save-runs target exists; a command without --out wrote something new
    under runs/ (its default) or nothing it was not asked to."""
    targets = [words[k + 1] for k, w in enumerate(words) if w in ("--out", "--save-runs")]
    for target in targets:
        assert (cwd / target).exists(), (words, target)
    if not targets and words[0] == "bench":
        assert set((cwd / "runs").rglob("*")) - before, (words, "no report under runs/")


def cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def page_steps(path: Path) -> list[list[list[str]]]:
    """A page's commands in order, grouped: those started with ``&`` with the one after them."""
    steps: list[list[list[str]]] = [[]]
    for words, background in page_commands(path):
        steps[-1].append(words)
        if not background:
            steps.append([])
    assert not steps[-1], (path.name, "a command in the background has no partner")
    return steps[:-1]


def run_step(step: list[list[str]], here: Path) -> None:
    """Starts the step's commands together (the last in the foreground) and waits for each,
    the foreground one first; every one left running is killed by its PID."""
    processes = [(start(words, here), words) for words in step]
    try:
        for process, words in reversed(processes):
            finish(process, words)
    finally:
        for process, _ in processes:
            if process.poll() is None:
                os.kill(process.pid, signal.SIGKILL)
                process.communicate(timeout=10)


SHOWN = [path for path in PAGES if page_commands(path)]


def test_the_pages_show_every_long_running_command():
    shown = {words[0] for path in SHOWN for words, _ in page_commands(path)}
    assert {"run", "figures", "sweep", "identify", "init", "bench", "golden", "device"} <= shown


@pytest.mark.parametrize("path", SHOWN, ids=[p.name for p in SHOWN])
def test_every_command_of_the_readme_and_the_docs_runs_shortened(path, tmp_path):
    bus = Bus()
    guarded = {GOLDEN: tree_digest(GOLDEN), DIAGRAMS: tree_digest(DIAGRAMS)}
    costs: list[tuple[str, float, float]] = []
    steps = page_steps(path)
    here = tmp_path / path.stem
    (here / "diagrams").mkdir(parents=True)
    for scenario in DIAGRAMS.glob("*.yaml"):
        shutil.copy(scenario, here / "diagrams")
    shutil.copytree(GOLDEN, here / "tests" / "golden")
    goldens = tree_digest(here / "tests" / "golden")
    later = [w for step in steps for w in step]
    for step in steps:
        later = later[len(step) :]
        full = [shortened(words, later, bus) for words in step]
        label = f"{path.name}: " + " & ".join(shlex.join(w) for w in step)
        before = set((here / "runs").rglob("*"))
        cpu, wall = cpu_seconds(), time.monotonic()
        run_step(full, here)
        costs.append((label, cpu_seconds() - cpu, time.monotonic() - wall))
        for words in full:
            assert_outputs(words, here, before)
    if any(w[:2] == ["golden", "--update"] for step in steps for w in step):
        assert tree_digest(here / "tests" / "golden") != goldens  # the copy was updated
    for folder, digest in guarded.items():
        assert tree_digest(folder) == digest, f"{folder} changed"
    width = max(len(c[0]) for c in costs)
    print(f"\n{'command':{width}}  cpu [s]  wall [s]")
    for label, cpu, wall in costs:
        print(f"{label:{width}}  {cpu:7.1f}  {wall:8.1f}")
    print(f"{'total':{width}}  {sum(c[1] for c in costs):7.1f}  {sum(c[2] for c in costs):8.1f}")


# --------------------------------------------------------------------------------------------
# The --set that shortens them: figures, sweep and golden read it as `satfault run --set`.


@pytest.fixture
def cli(capsys, monkeypatch, tmp_path):  # noqa: ANN001, ANN201
    """The `satfault` command run in this process, in ``tmp_path``: its exit status, stdout
    and stderr."""
    from satfault_drake.cli import main

    monkeypatch.chdir(tmp_path)

    def call(*args: object) -> tuple[int, str, str]:
        code = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return code, out, err

    return call


@pytest.mark.parametrize(
    "args, needles",
    [
        (["figures", "--set", "duration"], ["--set", "FIELD.PATH=VALUE"]),
        (["figures", "--set", "no_such_field=1"], ["no_such_field"]),
        (["figures", "--from", "runs/paper", "--set", "duration=1"], ["--set", "--from"]),
        (["figures", "--touch", "--set", "duration=-1"], ["duration"]),
        (["sweep", "sweep_fault_severity", "--set", "duration"], ["--set", "FIELD.PATH=VALUE"]),
        (["sweep", "sweep_fault_severity", "--set", "no_such_field=1"], ["no_such_field"]),
        (["golden", "ideal", "--set", "duration: 1"], ["--set", "FIELD.PATH=VALUE"]),
        (["golden", "--update", "--set", "no_such_field=1"], ["no_such_field"]),
    ],
)
def test_a_bad_set_is_one_line_exit_2_and_nothing_is_written(cli, tmp_path, args, needles):
    from conftest import assert_one_line_error

    (tmp_path / "tests" / "golden").mkdir(parents=True)
    code, _, err = cli(*args)
    assert code == 2
    assert_one_line_error(err, *needles)
    assert not (tmp_path / "runs").exists()
    assert not any((tmp_path / "tests" / "golden").iterdir())


SWEEP = """\
name: short
scenarios: [ideal]
set: [duration=10]
axes:
  - field: actuator.u_max
    values: [40]
mode: grid
metric: mean_e_tail
"""


def test_sweep_set_is_applied_after_the_files_and_kept_in_its_sweep_yaml(cli, tmp_path):
    """--set comes after the file's set: (the run's duration is the command line's), is
    recorded in sweep.yaml (which reruns the sweep as run) and in its digest: the same --set
    resumes, another is another sweep, refused."""
    import csv

    import yaml

    (tmp_path / "short.yaml").write_text(SWEEP)
    args = ("sweep", "short.yaml", "--out", "runs/s", "--workers", "1", "--quiet")
    code, _, err = cli(*args, "--set", "duration=0.2")
    assert code == 0, err
    stored = (tmp_path / "runs/s/sweep.yaml").read_text()
    assert yaml.safe_load(stored)["set"] == ["duration=10", "duration=0.2"]
    (row,) = csv.DictReader((tmp_path / "runs/s/results.csv").open())
    assert (row["status"], float(row["t_end"])) == ("completed", 0.2)
    code, _, err = cli(*args, "--set", "duration=0.3")
    assert code == 2
    assert "another sweep" in err and "digest" in err
    code, out, err = cli("sweep", "short.yaml", "--out", "runs/s", "--set", "duration=0.2")
    assert code == 0, err
    assert "; 0 run now" in out and ", 1 already done" in out
    from satfault_drake.sweep import load_sweep

    again = load_sweep(tmp_path / "runs/s/sweep.yaml")
    assert again.digest == load_sweep(tmp_path / "short.yaml", extra_set=["duration=0.2"]).digest
    assert again.scenarios[0].duration == 0.2


def test_figures_set_shortens_every_run_it_saves(cli, tmp_path):
    code, out, err = cli(
        "figures", "--out", "runs/f", "--save-runs", "runs/p", "--set", "duration=0.05"
    )
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "runs/f").iterdir()) == [
        f"fig{k}.png" for k in range(1, 6)
    ]
    import yaml

    for name in ("fig1_law6_saturation", "fig3_proposed_sat_fault", "ideal"):
        saved = yaml.safe_load((tmp_path / "runs/p" / name / "scenario.yaml").read_text())
        assert saved["duration"] == 0.05, name


def test_golden_set_checks_a_shorter_run_against_its_goldens_first_samples(cli, tmp_path):
    """A 0.5 s run of `ideal` matches the first 0.5 s of its 30 s golden; the same run with
    a gain changed does not (the check compares, it does not merely pass)."""
    short = ("golden", "ideal", "--golden-dir", GOLDEN, "--set", "duration=0.5")
    code, out, err = cli(*short)
    assert (code, out.splitlines()[0]) == (0, "ideal: matches its golden"), err
    code, out, err = cli(*short, "--set", "controller.gains.K_s=[5.5,5.5]")
    assert code == 1
    assert "DIFFERS" in out
