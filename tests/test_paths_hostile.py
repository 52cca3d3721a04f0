"""Every path a command is given, against a hostile user (issue 27, items 1, 2, 5, 16 and 19).

``..`` through a folder that does not exist, symlinks (to a folder, to a file, leading nowhere,
in a loop), names of 255 and 256 bytes, a path of more than 4096 bytes, spaces, newlines, a
leading ``-`` and bytes that are not UTF-8, given to every command that writes (run, sweep,
figures, plot, animate, diagram, bench, identify, golden) and to one that only reads (compare).
Each must either write inside its own output path or be refused in one line with exit 2; the
whole surrounding tree (every file and link outside the output path) is hashed before and
after. Runs are 0.05 s of simulated time, in-process (``satfault_drake.cli.main``); a real
process only where one is killed.
"""

from __future__ import annotations

import importlib
import io
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import types
from pathlib import Path

import pytest
from conftest import DIAGRAMS, assert_one_line_error, satfault
from test_sweep_hostile import tree

from satfault_drake import files
from satfault_drake.cli import main
from satfault_drake.files import BadInput

SHORT = ("--set", "duration=0.02")


def tiny_scenario(
    folder: Path, name: str = "tiny", source: str = "fig3_proposed_sat_fault", duration=0.02
) -> Path:
    """A bundled scenario cut short, as a file ``folder/NAME.yaml``."""
    text = (DIAGRAMS / f"{source}.yaml").read_text()
    text = re.sub(r"(?m)^duration:.*$", f"duration: {duration}", text)
    text = re.sub(r"(?m)^name:.*$", f"name: {name}", text)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.yaml"
    path.write_text(text)
    return path


def changes(before: dict[str, str], after: dict[str, str]) -> set[str]:
    return {k for k in before.keys() | after.keys() if before.get(k) != after.get(k)}


def hidden_leftovers(folder: Path) -> list[str]:
    return [str(p) for p in folder.rglob("*") if ".satfault-" in p.name]


# --------------------------------------------------------------------------------------------
# The sandbox: a working folder with a user's files, a run and links of every kind.


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    root = tmp_path_factory.mktemp("paths") / "sandbox"
    work = root / "work"
    (work / "USERDIR" / "sub").mkdir(parents=True)
    (work / "USERDIR" / "notes.txt").write_text("precious\n")
    (work / "USERDIR" / "sub" / "thesis.tex").write_text("x\n")
    (work / "precious.txt").write_text("a file\n")
    for suffix in (".png", ".html", ".svg", ".json", ".npz"):
        (work / f"existing{suffix}").write_text(f"the user's {suffix}\n")
        (work / f"link{suffix}").symlink_to(f"existing{suffix}")
        (work / f"dangling{suffix}").symlink_to("nowhere/at/all")
        (work / f"loop{suffix}").symlink_to(f"loop{suffix}")
    (work / "link_dir").symlink_to("USERDIR", target_is_directory=True)
    (work / "dangling").symlink_to("nowhere/at/all")
    (work / "dangling_dir").symlink_to("no_such_folder", target_is_directory=True)
    (work / "loop").symlink_to("loop")
    (work / "filelink").symlink_to("precious.txt")
    scenarios = work / "scenarios"
    tiny_scenario(scenarios)
    for name in ("fig1_law6_saturation", "fig3_proposed_sat_fault", "ideal"):
        tiny_scenario(scenarios, name, name, 0.01)
        assert (
            main(["run", str(scenarios / f"{name}.yaml"), "--out", str(work / "runs" / name)]) == 0
        )
    shutil.copytree(work / "runs" / "ideal", work / "run")
    (work / "sweep.yaml").write_text(
        "name: paths\nscenarios: [scenarios/tiny.yaml]\naxes:\n"
        "  - {field: actuator.delta, values: [0.0]}\n"
    )
    (work / "gd").mkdir()
    tiny_scenario(work / "gd")
    (work / "gold").mkdir()
    outside = root / "outside"  # beside the working folder: a user's other project
    outside.mkdir()
    (outside / "keep.txt").write_text("keep\n")
    return root


@pytest.fixture
def sandbox(template, tmp_path, monkeypatch):
    root = tmp_path / "sandbox"
    shutil.copytree(template, root, symlinks=True)
    monkeypatch.chdir(root / "work")
    return root


@pytest.fixture
def quick_tools(monkeypatch):
    """The bench, identify, the figures' drawing and the sweep's worker pool replaced by quick
    stand-ins: their own work is tested elsewhere; here only where their output goes."""
    from matplotlib.figure import Figure

    from satfault_drake import bench, identify, plotting
    from satfault_drake.cli import figures as cli_figures
    from satfault_drake.sweep import executors, heatmap
    from satfault_drake.sweep import run as sweep_run

    def small(*args, **kwargs):
        return Figure(figsize=(1, 1))

    monkeypatch.setattr(
        cli_figures, "_paper_figures", lambda runs: {n: small() for n in cli_figures.FIGURE_FILES}
    )
    monkeypatch.setattr(plotting, "fig_quick_look", small)
    monkeypatch.setattr(heatmap, "plot_heatmap", small)
    monkeypatch.setattr(bench, "run_bench", lambda *a, **k: {"rows": [], "targets": []})
    monkeypatch.setattr(bench, "format_table", lambda report: "table")
    fake = types.SimpleNamespace(
        method="momentum",
        rows=1,
        condition=1.0,
        residual_rms=0.0,
        info={"residual_relative": 0.0, "excluded": [], "excluded_fraction": 0.0},
        as_dict=lambda: {"theta": [1.0]},
    )
    monkeypatch.setattr(identify, "identify_run", lambda *a, **k: fake)
    monkeypatch.setattr(
        sweep_run, "run_local", lambda pending, w: map(executors.run_point, pending)
    )


# --------------------------------------------------------------------------------------------
# The fuzz: every path argument of every command, with every hostile path.

# (template, expected to be refused): {E} a name that exists, {N} a new one, {S} the suffix.
CASES = [
    ("nt/../{E}", True),
    ("{E}", True),
    ("nt/../nt2/../{N}", False),
    ("link_dir/{N}", False),
    ("link_dir/../{E}", True),
    ("{L}", True),
    ("dangling{S}", True),
    ("dangling_dir/{N}", True),
    ("loop{S}", True),
    ("loop/{N}", True),
    ("{a255}", False),
    ("{b256}", True),
    ("{deep}", True),
    ("with space{S}", False),
    ("-lead{S}", False),
    ("new\nline{S}", True),
    ("bad\udcff{S}", True),
    ("..", True),
    (".", True),
    ("/", True),
    ("precious.txt/{N}", True),
    ("filelink", True),
    ("filelink/{N}", True),
    ("USERDIR/sub/../../nt/../{E}", True),
]


def path_of(template_text: str, kind: str, suffix: str) -> str:
    folder = kind == "folder"
    fields = {
        "E": "USERDIR" if folder else f"existing{suffix}",
        "N": "new" + suffix,
        "S": suffix,
        "L": "link_dir" if folder else f"link{suffix}",
        "a255": "a" * (255 - len(suffix)) + suffix,
        "b256": "b" * (256 - len(suffix)) + suffix,
        "deep": "d/" * 2048 + "new" + suffix,
    }
    return template_text.format(**fields)


# command: (argv for the path P, the output's kind, its suffix, the cases run (None: all)).
COMMANDS = {
    "run": (["run", "scenarios/tiny.yaml", *SHORT, "--out={P}"], "folder", "", None),
    "sweep": (["sweep", "sweep.yaml", "--quiet", "--out={P}"], "folder", "", None),
    "figures": (["figures", "--from", "runs", "--out={P}"], "folder", "", [0, 2, 5, 6, 9, 11, 12]),
    "plot": (["plot", "run", "--out={P}"], "file", ".png", None),
    "animate": (["animate", "run", "--out={P}"], "file", ".html", [0, 1, 2, 3, 5, 6, 11, 15]),
    "diagram": (["diagram", "scenarios/tiny.yaml", "--out={P}"], "file", ".svg", None),
    "bench": (["bench", "scenarios/tiny.yaml", "--no-scipy", "--out={P}"], "file", ".json", None),
    "identify": (["identify", "run", "--out={P}"], "file", ".json", None),
    "golden": (
        ["golden", "tiny", "--update", "--diagrams", "gd", "--golden-dir={P}"],
        "dir",
        "",
        None,
    ),
}


def expected_output(path: str, work: Path, kind: str) -> Path:
    """Where a path leads, by the standard library: its folder resolved, its last name kept
    (resolved too for a folder that must exist)."""
    given = Path(path)
    if given.name in ("", ".", "..") or kind == "dir":
        return Path(os.path.realpath(work / given))
    return Path(os.path.realpath(work / given.parent)) / given.name


def check_case(
    argv: list[str], path: str, kind: str, sandbox: Path, capsys, refused: bool
) -> str | None:
    """Runs one case; None when it kept its promise, else what went wrong."""
    work = sandbox / "work"
    before = tree(sandbox)
    try:
        code = main(argv)
    except Exception as e:  # a traceback is a broken promise, reported with the case
        return f"raised {type(e).__name__}: {e}"
    captured = capsys.readouterr()
    after = tree(sandbox)
    changed = changes(before, after)
    if code == 2:
        lines = captured.err.strip().splitlines()
        if len(lines) != 1 or not lines[0].startswith("satfault: error: "):
            return f"exit 2 without one error line: {captured.err!r}"
        if changed:
            return f"refused, yet changed {sorted(changed)[:3]}"
        return None if refused else f"refused: {lines[0]}"
    if code != 0:
        return f"exit {code}: {captured.err!r}"
    if refused:
        return "accepted a path that must be refused"
    target = expected_output(path, work, kind)
    key = str(target.relative_to(sandbox))
    for k in changed:
        inside = k == key or k.startswith(key + "/")
        new_parent = k not in before and key.startswith(k + "/")
        if not (inside or new_parent):
            return f"changed {k!r} outside the output {key!r}"
    if not changed or not os.path.lexists(target):
        return f"exit 0 but nothing written at {key!r}"
    return None


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_output_path_is_written_inside_itself_or_refused_in_one_line(
    command, template, sandbox, quick_tools, capsys
):
    argv_template, kind, suffix, subset = COMMANDS[command]
    failures = []
    for k, (case, refused) in enumerate(CASES):
        if subset is not None and k not in subset:
            continue
        path = path_of(case, kind, suffix)
        if command == "figures" and "{E}" in case and "precious" not in case:
            refused = False  # an existing folder without figures: they are written into it
        if kind == "dir":  # --golden-dir: a folder that must exist, where the goldens go
            if path in (".", "..", "/"):
                continue  # the working folder, its parent, the root: existing folders, not ours
            refused = not os.path.isdir(sandbox / "work" / path)
        argv = [a.replace("{P}", path) for a in argv_template]
        problem = check_case(argv, path, kind, sandbox, capsys, refused)
        if problem:
            failures.append(f"{case!r}: {problem}")
        leftovers = hidden_leftovers(sandbox)
        if leftovers:
            failures.append(f"{case!r}: left {leftovers[:2]}")
        shutil.rmtree(sandbox)  # a fresh sandbox for the next case
        shutil.copytree(template, sandbox, symlinks=True)
        os.chdir(sandbox / "work")  # the working folder made again
    assert failures == []


HOSTILE_INPUTS = [
    "nt/../run",
    "loop",
    "loop/x",
    "dangling",
    "dangling_dir/x",
    "filelink",
    "link_dir",
    "a" * 256,
    "d/" * 2100,
    "new\nline",
    "bad\udcff",
    "-lead",
]
# Every input path argument, with its output sent to outs/ (the only place allowed to change).
INPUT_COMMANDS = {
    "run": ["run", "{P}", *SHORT, "--out", "outs/r"],
    "plot": ["plot", "{P}", "--out", "outs/p.png"],
    "animate": ["animate", "{P}", "--out", "outs/a.html"],
    "diagram": ["diagram", "{P}", "--out", "outs/d.svg"],
    "identify": ["identify", "{P}", "--out", "outs/i.json"],
    "identify --scenario": ["identify", "run/log.npz", "--scenario", "{P}", "--out", "outs/i.json"],
    "sweep": ["sweep", "{P}", "--quiet", "--out", "outs/s"],
    "figures --from": ["figures", "--from", "{P}", "--out", "outs/f"],
    "golden --diagrams": ["golden", "tiny", "--diagrams", "{P}", "--golden-dir", "gold"],
    "bench": ["bench", "{P}", "--no-scipy", "--out", "outs/b.json"],
    "compare": ["compare", "{P}", "run"],
}


@pytest.mark.parametrize("command", list(INPUT_COMMANDS))
def test_every_input_path_is_read_or_refused_in_one_line(command, sandbox, capsys, monkeypatch):
    failures = []
    for path in HOSTILE_INPUTS:
        argv = [a.replace("{P}", path) for a in INPUT_COMMANDS[command]]
        before = tree(sandbox)
        # stderr as Python's own (errors="backslashreplace"), for the bytes that are not UTF-8
        stderr = io.TextIOWrapper(io.BytesIO(), "utf-8", errors="backslashreplace")
        monkeypatch.setattr(sys, "stderr", stderr)
        try:
            code = main(argv)
        except Exception as e:
            failures.append(f"{path!r}: raised {type(e).__name__}: {e}")
            continue
        stderr.flush()
        err = stderr.buffer.getvalue().decode("utf-8")
        capsys.readouterr()
        moved = [k for k in changes(before, tree(sandbox)) if not k.startswith("work/outs")]
        if moved:
            failures.append(f"{path!r}: changed {moved[:3]}")
        lines = err.strip().splitlines()
        if code != 2 or len(lines) != 1 or not lines[0].startswith("satfault: error: "):
            failures.append(f"{path!r}: exit {code}, {err[-300:]!r}")
    assert failures == []


def test_bytes_that_are_not_utf8_in_a_real_process_are_one_line(sandbox):
    before = tree(sandbox)
    proc = satfault("run", "scenarios/tiny.yaml", "--out", "bad\udcff", cwd=sandbox / "work")
    assert proc.returncode == 2  # the argument as the bytes b"bad\xff"
    assert_one_line_error(proc.stderr, "--out 'bad\\udcff'", "not UTF-8")
    assert tree(sandbox) == before


@pytest.mark.parametrize(
    "path", ["nt/../run", "link_dir", "dangling", "loop", "loop/x", "a" * 256, "d/" * 2100, "."]
)
def test_compare_reads_hostile_paths_and_writes_nothing(path, sandbox, capsys):
    before = tree(sandbox)
    code = main(["compare", path, "run"])
    err = capsys.readouterr().err
    assert code in (0, 2), err
    if code == 2:
        assert_one_line_error(err)
    assert tree(sandbox) == before


@pytest.mark.parametrize("name", ["../tiny", "gd/tiny", "..", "tiny\n", "/etc/passwd", "-x"])
def test_golden_names_that_are_not_one_name_are_refused(name, sandbox, capsys):
    before = tree(sandbox)
    code = main(["golden", name, "--update", "--diagrams", "gd", "--golden-dir", "gold"])
    assert code == 2
    assert_one_line_error(capsys.readouterr().err)
    assert tree(sandbox) == before


# --------------------------------------------------------------------------------------------
# Item 1: MISSING/../EXISTING.


def test_a_run_into_missing_dotdot_existing_is_refused_and_no_folder_is_made(sandbox, capsys):
    before = tree(sandbox)
    for extra in ((), ("--force",)):
        code = main(["run", "scenarios/tiny.yaml", *SHORT, "--out", "nothere/../USERDIR", *extra])
        assert code == 2
        assert_one_line_error(capsys.readouterr().err, "--out nothere/../USERDIR")
    assert tree(sandbox) == before
    assert not (sandbox / "work" / "nothere").exists()


def test_missing_dotdot_new_writes_the_new_folder_only(sandbox, capsys):
    before = tree(sandbox)
    assert main(["run", "scenarios/tiny.yaml", *SHORT, "--out", "nothere/../fresh"]) == 0
    after = tree(sandbox)
    assert {k for k in changes(before, after) if not k.startswith("work/fresh/")} == {"work/fresh"}
    assert sorted(p.name for p in (sandbox / "work" / "fresh").iterdir()) == [
        "log.npz",
        "scenario.yaml",
        "summary.json",
    ]


@pytest.mark.parametrize(
    "argv",
    [
        ["plot", "run", "--out", "nt/../existing.png"],
        ["animate", "run", "--out", "nt/../existing.html"],
        ["diagram", "scenarios/tiny.yaml", "--out", "nt/../existing.svg"],
        ["bench", "scenarios/tiny.yaml", "--out", "nb/../existing.json"],
        ["identify", "run", "--out", "nb/../existing.json"],
    ],
    ids=lambda argv: argv[0],
)
def test_a_file_behind_missing_dotdot_is_not_overwritten(argv, sandbox, capsys):
    before = tree(sandbox)
    assert main(argv) == 2
    assert_one_line_error(capsys.readouterr().err, argv[-1], "already exists", "--force")
    assert tree(sandbox) == before


def test_a_refused_sweep_makes_no_folder(sandbox, capsys):
    before = tree(sandbox)
    assert main(["sweep", "sweep.yaml", "--quiet", "--out", "nothere/../USERDIR"]) == 2
    assert_one_line_error(capsys.readouterr().err, "USERDIR", "not a sweep's")
    assert tree(sandbox) == before


def test_the_api_writes_resolve_too(sandbox):
    from satfault_drake.files import atomic_folder, write_atomic

    before = tree(sandbox)
    write_atomic("nt/../fresh.txt", "new")  # the same place as fresh.txt, and no nt/ made
    with atomic_folder("nt/../fresh_dir") as tmp:
        (tmp / "a").write_text("a")
    assert changes(before, tree(sandbox)) == {
        "work/fresh.txt",
        "work/fresh_dir",
        "work/fresh_dir/a",
    }
    with pytest.raises(FileExistsError):
        write_atomic("nt/../existing.png", "over", replace=False)
    assert (sandbox / "work" / "existing.png").read_text() == "the user's .png\n"


# --------------------------------------------------------------------------------------------
# Item 2: a scenario's name never leads out of runs/.


@pytest.mark.parametrize(
    "name",
    [
        "x/../../../USERDIR",
        "../../outside",
        "/abs/path",
        "..",
        ".hidden",
        "-dash",
        "a\nb",
        "é" * 99,
    ],
)
def test_a_scenario_name_with_folders_stays_in_runs(name, sandbox, capsys, monkeypatch):
    deep = sandbox / "work" / "a" / "b" / "c"
    deep.mkdir(parents=True)
    text = (sandbox / "work" / "scenarios" / "tiny.yaml").read_text()
    escaped = name.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    (deep / "s.yaml").write_text(re.sub(r"(?m)^name:.*$", f'name: "{escaped}"', text))
    monkeypatch.chdir(deep)
    before = tree(sandbox)
    assert main(["run", "s.yaml"]) == 0, capsys.readouterr().err
    new = changes(before, tree(sandbox))
    runs = [k for k in new if k.count("/") == 5 and k.startswith("work/a/b/c/runs/")]
    assert len(runs) == 1 and all(k.startswith("work/a/b/c/runs") for k in new), new
    folder = Path(runs[0]).name
    assert files.is_plain_name(folder) and not folder.startswith((".", "-"))
    assert len(folder.encode()) <= 16 + files.SAFE_NAME_BYTES


def test_safe_name_keeps_ordinary_names_and_makes_others_one_name():
    assert files.safe_name("fig3_proposed_sat_fault") == "fig3_proposed_sat_fault"
    assert files.safe_name("v1.2-run+x=3") == "v1.2-run+x=3"
    for name in ["x/../../../y", "..", "/", "", "\x00\x1b", "a" * 1000, "\ud800", "..\\..\\x"]:
        safe = files.safe_name(name)
        assert files.is_plain_name(safe) and ".." not in safe, (name, safe)
        assert len(safe.encode()) <= files.SAFE_NAME_BYTES


# --------------------------------------------------------------------------------------------
# Item 5: long names checked before the run; hidden names kept short.


@pytest.mark.parametrize("length", [236, 255])
def test_a_long_legal_out_name_is_written(length, sandbox, quick_tools, capsys):
    name = "r" * length
    assert main(["run", "scenarios/tiny.yaml", *SHORT, "--out", name]) == 0, capsys.readouterr()
    assert (sandbox / "work" / name / "summary.json").is_file()
    assert hidden_leftovers(sandbox) == []
    assert main(["plot", name, "--out", name + "/" + "p" * (255 - 4) + ".png"]) == 0


def test_a_name_too_long_is_refused_before_the_run_naming_the_users_path(
    sandbox, capsys, monkeypatch
):
    simulate = importlib.import_module("satfault_drake.simulate")  # the module

    def never(*a, **k):
        raise AssertionError("simulated before the output path was checked")

    monkeypatch.setattr(simulate, "run_simulation", never)
    before = tree(sandbox)
    for out in ("r" * 256, "ok/" + "r" * 256 + "/x", "d/" * 2100):
        assert main(["run", "scenarios/tiny.yaml", "--out", out]) == 2
        err = capsys.readouterr().err
        assert_one_line_error(err, f"--out {out[:150]}")
        assert ".satfault-" not in err  # never a hidden name the user did not give
    assert tree(sandbox) == before


def test_hidden_names_of_a_long_output_fit_and_are_recognised(tmp_path):
    long = "n" * 255
    stem = files._hidden_stem(long)
    assert len(f".{stem}.satfault-new-XXXXXXXX".encode()) <= 255
    assert files._hidden_stem("short") == "short"  # the names of ordinary outputs as before
    leftover = tmp_path / f".{stem}.satfault-new-abcd1234"
    leftover.mkdir()
    assert files.recover_folder(tmp_path / long) == [f"{leftover}: removed (an unfinished write)"]


# --------------------------------------------------------------------------------------------
# Item 16: temporary files a kill -9 left are removed by the next write, and only those.

KILLED_WRITER = """
import os, signal, sys
import numpy as np
from satfault_drake import files, golden, identify

def die(f):
    f.write(b"half a file")
    f.flush()
    os.kill(os.getpid(), signal.SIGKILL)

folder = sys.argv[1]
if sys.argv[2] == "golden":
    np.savez_compressed = lambda f, **k: die(f)
    golden.save_golden("ideal", {"t": np.zeros(3)}, folder)
else:
    files.write_atomic(os.path.join(folder, "theta.json"), die)
"""


@pytest.mark.parametrize("writer", ["golden", "identify"])
def test_kill_9_leftovers_are_removed_by_the_next_write_and_nothing_else(tmp_path, writer):
    import numpy as np

    from satfault_drake import golden

    folder = tmp_path / "golden"
    folder.mkdir()
    (folder / "ideal.npz").write_bytes(b"the previous golden")
    proc = subprocess.run(
        [sys.executable, "-c", KILLED_WRITER, str(folder), writer], timeout=120, capture_output=True
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    leftovers = [p for p in folder.iterdir() if p.name.endswith(".tmp")]
    assert len(leftovers) == 1 and ".satfault-" in leftovers[0].name
    # Not ours: a user's file of a like name, a link named as ours, a folder named as ours.
    (folder / ".notes.txt.abcdefgh.tmp").write_text("a user's\n")
    (folder / "victim").write_text("victim\n")
    (folder / ".x.satfault-abcdefgh.tmp").symlink_to("victim")
    (folder / ".y.satfault-abcdefgh.tmp").mkdir()
    # A live writer's: locked by another process.
    live = folder / ".z.satfault-abcdefgh.tmp"
    live.write_text("being written\n")
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(live)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        before = {p.name for p in folder.iterdir()}
        golden.save_golden("ideal", {"t": np.arange(30.0)}, folder)
        after = {p.name for p in folder.iterdir()}
        assert before - after == {leftovers[0].name}
        assert after - before == set()
        assert (
            folder / "victim"
        ).read_text() == "victim\n" and live.read_text() == "being written\n"
    finally:
        holder.kill()
        holder.wait(timeout=30)


HOLDER = """
import fcntl, os, sys, time
fd = os.open(sys.argv[1], os.O_RDONLY)
fcntl.flock(fd, fcntl.LOCK_EX)
print("locked", flush=True)
time.sleep(120)
"""


def test_concurrent_writers_and_cleaners_never_lose_a_write(tmp_path):
    errors = []

    def write(k):
        try:
            for i in range(30):
                files.write_atomic(tmp_path / f"f{k}.txt", f"{k} {i}\n")
        except Exception as e:
            errors.append(e)

    threads = [threading.Thread(target=write, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"f{k}.txt" for k in range(4)]


# --------------------------------------------------------------------------------------------
# Item 19: a second run into one --out, in the command's words.


def test_a_run_written_there_meanwhile_is_kept_and_the_cli_says_force(sandbox, capsys, monkeypatch):
    simulate = importlib.import_module("satfault_drake.simulate")  # the module

    real = simulate.run_simulation
    other = sandbox / "work" / "out"

    def with_a_rival(*a, **k):
        result = real(*a, **k)
        shutil.copytree(sandbox / "work" / "run", other)  # another run finished first
        return result

    monkeypatch.setattr(simulate, "run_simulation", with_a_rival)
    assert main(["run", "scenarios/tiny.yaml", *SHORT, "--out", "out"]) == 2
    err = capsys.readouterr().err
    assert_one_line_error(err, "--out out", "--force", "changed while this run ran")
    assert "force=True" not in err
    assert tree(other) == tree(sandbox / "work" / "run")  # the other run, untouched


def test_a_file_made_while_plot_drew_is_kept_and_named(sandbox, capsys, monkeypatch):
    from matplotlib.figure import Figure

    from satfault_drake import plotting

    mine = sandbox / "work" / "look.png"

    def draw_while_another_writes(*args, **kwargs):
        mine.write_text("made meanwhile\n")
        return Figure(figsize=(1, 1))

    monkeypatch.setattr(plotting, "fig_quick_look", draw_while_another_writes)
    assert main(["plot", "run", "--out", "look.png"]) == 2
    assert_one_line_error(capsys.readouterr().err, "look.png", "made while", "--force")
    assert mine.read_text() == "made meanwhile\n"
    assert hidden_leftovers(sandbox) == []


def test_a_folder_filled_at_the_rename_instant_is_never_replaced_without_force(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(FileExistsError), files.atomic_folder(out, replace=False) as tmp:
        (tmp / "mine").write_text("mine")
        out.mkdir()
        (out / "theirs").write_text("theirs")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert [p.name for p in out.iterdir()] == ["theirs"]


def test_a_folder_a_live_writer_fills_is_refused(tmp_path):
    out = tmp_path / "out"
    with files.atomic_folder(out) as tmp:
        (tmp / "a").write_text("a")
        with pytest.raises(BadInput, match="another satfault command is writing into it now"):
            files.check_output_folder(out, False)
    assert [p.name for p in out.iterdir()] == ["a"]


def test_the_api_keeps_its_own_wording(tmp_path):
    from satfault_drake.simulate import _refuse_nonempty

    out = tmp_path / "r"
    out.mkdir()
    (out / "x").write_text("x")
    with pytest.raises(FileExistsError, match="pass force=True"):
        _refuse_nonempty(out, False)
