"""satfault run (and the commands beside it) against a hostile user: --force on folders that are
not runs, symlinks, kill -9 at the rename instant, SIGTERM and SIGHUP, a run that never ends,
bad bytes, alias bombs, corrupt caches, mismatched logs, and inputs accepted that should not be.

Each test reproduces the input or the fault and checks the promised outcome: nothing outside
the output path changed (hashed), the exit status, one line naming the field or path, and the
state on disk after the fault. Runs are 0.2-0.5 s of simulated time (the sweep's own hostile
cases are in test_sweep_hostile.py).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import DIAGRAMS, assert_one_line_error, handler_installed, satfault
from test_sweep_hostile import tree

FIG3 = DIAGRAMS / "fig3_proposed_sat_fault.yaml"
SHORT = ("--set", "duration=0.2")


def run_cmd(scenario: Path, out: Path | str, *extra: str, cwd=None, env=None):
    return satfault("run", scenario, *SHORT, "--out", out, *extra, cwd=cwd, env=env)


def duration_of(run: Path) -> float:
    return json.loads((run / "summary.json").read_text())["duration"]


# --------------------------------------------------------------------------------------------
# Item 2: --force replaces only a previous output of the same command.


def test_force_refuses_a_folder_holding_the_scenario_and_notes(tmp_path):
    proj = tmp_path / "proj"
    proj.mkdir()
    (proj / "my.yaml").write_text(FIG3.read_text())
    (proj / "notes.txt").write_text("my notes\n")
    before = tree(tmp_path)
    proc = run_cmd(proj / "my.yaml", proj, "--force")
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, f"--out {proj}", "holds the input")
    assert tree(tmp_path) == before


def test_force_refuses_a_folder_that_is_not_a_run(tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("not a run\n")
    (other / "summary.json").write_text("{}")  # a marker alone is not enough
    before = tree(tmp_path)
    proc = run_cmd(FIG3, other, "--force")
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, f"--out {other}", "'notes.txt'", "not a previous output")
    assert tree(tmp_path) == before


@pytest.mark.parametrize("target", [".", "/", ".."])
def test_force_refuses_the_working_folder_its_ancestors_and_the_root(tmp_path, target):
    work = tmp_path / "work"
    work.mkdir()
    (work / "keep.txt").write_text("keep\n")
    before = tree(tmp_path)
    proc = run_cmd(FIG3, target, "--force", cwd=work)
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, f"--out {target}:", "working folder")
    assert tree(tmp_path) == before


def test_force_replaces_a_previous_run_and_nothing_beside_it(tmp_path):
    out = tmp_path / "runs" / "r"
    assert run_cmd(FIG3, out).returncode == 0
    (tmp_path / "runs" / "neighbour.txt").write_text("beside the run\n")
    neighbours = {k: v for k, v in tree(tmp_path).items() if not k.startswith("runs/r")}
    proc = satfault("run", FIG3, "--set", "duration=0.3", "--out", out, "--force")
    assert proc.returncode == 0, proc.stderr
    assert duration_of(out) == 0.3
    after = tree(tmp_path)
    assert {k: v for k, v in after.items() if not k.startswith("runs/r")} == neighbours
    assert sorted(p.name for p in out.iterdir()) == ["log.npz", "scenario.yaml", "summary.json"]


def test_force_replaces_a_run_folder_with_its_own_figures(tmp_path):
    out = tmp_path / "r"
    assert run_cmd(FIG3, out).returncode == 0
    assert satfault("plot", out).returncode == 0  # quick_look.png inside the run folder
    proc = run_cmd(FIG3, out, "--force")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["log.npz", "scenario.yaml", "summary.json"]


def test_a_figure_over_a_symlink_replaces_the_link_not_its_target(tmp_path):
    run = tmp_path / "r"
    assert run_cmd(FIG3, run).returncode == 0
    victim = tmp_path / "victim.png"
    victim.write_bytes(b"the user's picture")
    link = tmp_path / "look.png"
    link.symlink_to(victim)
    assert satfault("plot", run, "--out", link).returncode == 2  # exists: refused
    assert satfault("plot", run, "--out", link, "--force").returncode == 0
    assert victim.read_bytes() == b"the user's picture"  # never written through the link
    assert not link.is_symlink() and link.read_bytes().startswith(b"\x89PNG")


# --------------------------------------------------------------------------------------------
# Items 3 and 9: a symlinked --out, and output paths checked before the run.


@pytest.mark.parametrize("force", [False, True])
def test_symlinked_out_is_refused_and_nothing_is_written(tmp_path, force):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "data.txt").write_text("precious\n")
    link = tmp_path / "o"
    link.symlink_to(victim)
    before = tree(tmp_path)
    proc = run_cmd(FIG3, link, *(["--force"] if force else []))
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, f"--out {link}", "symlink")
    assert tree(tmp_path) == before  # no run over the link, no hidden folder beside it


def test_a_run_folder_holding_a_symlink_is_not_replaced(tmp_path):
    out = tmp_path / "r"
    assert run_cmd(FIG3, out).returncode == 0
    (out / "log.npz").unlink()
    (out / "log.npz").symlink_to(tmp_path / "elsewhere.npz")
    before = tree(tmp_path)
    proc = run_cmd(FIG3, out, "--force")
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, f"--out {out}", "symlink")
    assert tree(tmp_path) == before


def test_output_paths_are_checked_before_simulating(tmp_path):
    a_file = tmp_path / "file.txt"
    a_file.write_text("a file\n")
    before = tree(tmp_path)
    long_run = ("--set", "duration=60")  # refused in seconds, not after a minute of simulation
    start = time.perf_counter()
    for out, needle in ((a_file, "is not a folder"), (a_file / "run", "is not a folder")):
        proc = satfault("run", FIG3, *long_run, "--out", out, "--force")
        assert proc.returncode == 2
        assert_one_line_error(proc.stderr, f"--out {out}", needle)
    assert time.perf_counter() - start < 40
    assert tree(tmp_path) == before


def test_a_read_only_parent_is_named_before_the_run(tmp_path, monkeypatch):
    from satfault_drake import files
    from satfault_drake.files import BadInput, check_output_folder

    parent = tmp_path / "ro"
    parent.mkdir()
    real = os.access
    monkeypatch.setattr(files.os, "access", lambda p, m: False if Path(p) == parent else real(p, m))
    with pytest.raises(BadInput, match=rf"--out {parent}/run: {parent} is not writable"):
        check_output_folder(parent / "run", False)


# --------------------------------------------------------------------------------------------
# Item 4: kill -9 at the rename instant; the next run recovers by itself.

KILLER = """
import os, signal, sys
import satfault_drake.files as files
from satfault_drake.cli import main

mode = sys.argv[1]
real_exchange, real_rename = files._exchange, os.rename


def die():
    os.kill(os.getpid(), signal.SIGKILL)


def exchange(a, b):
    if mode == "before_exchange":
        die()
    done = real_exchange(a, b)
    die()


def rename(a, b):
    real_rename(a, b)
    if ".satfault-old-" in str(b):
        die()  # between the two renames: the old output set aside, the new not yet in place


if mode == "between_renames":
    files._exchange = lambda a, b: False
    os.rename = rename
else:
    files._exchange = exchange
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize(
    "mode,expected", [("before_exchange", 0.2), ("after_exchange", 0.3), ("between_renames", 0.3)]
)
def test_kill_9_at_the_rename_instant_leaves_the_old_or_the_new_run(tmp_path, mode, expected):
    out = tmp_path / "k9"
    assert run_cmd(FIG3, out).returncode == 0  # the old run: 0.2 s
    (tmp_path / "neighbour.txt").write_text("beside\n")
    script = tmp_path / "killer.py"
    script.write_text(KILLER)
    neighbours = {k: v for k, v in tree(tmp_path).items() if not k.startswith(("k9", ".k9"))}
    args = ["run", str(FIG3), "--set", "duration=0.3", "--out", str(out), "--force"]
    proc = subprocess.run([sys.executable, str(script), mode, *args], capture_output=True)
    assert proc.returncode == -signal.SIGKILL
    if mode == "between_renames":
        assert not out.exists()  # the instant the issue found: the user's path empty
    else:
        assert duration_of(out) == expected  # the exchange is one step
    # The next command on that path recovers by itself: here a run without --force, refused
    # because the (recovered) folder is not empty.
    again = run_cmd(FIG3, out)
    assert again.returncode == 2
    assert_one_line_error(again.stderr, f"--out {out}", "not empty")
    assert duration_of(out) == expected
    after = tree(tmp_path)
    assert not [k for k in after if k.startswith(".k9")]  # no hidden leftovers
    assert {k: v for k, v in after.items() if not k.startswith(("k9", ".k9"))} == neighbours


def test_recovery_leaves_a_live_writers_folder_alone(tmp_path):
    import fcntl

    from satfault_drake.files import recover_folder

    out = tmp_path / "r"
    live = tmp_path / ".r.satfault-new-abcdefgh"
    live.mkdir()
    fd = os.open(live, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        assert recover_folder(out) == []
        assert live.is_dir()
    finally:
        os.close(fd)
    assert recover_folder(out) and not live.exists()


# --------------------------------------------------------------------------------------------
# Item 5: SIGTERM and SIGHUP are Ctrl-C.


@pytest.mark.parametrize(
    "signum, backend",
    [
        (signal.SIGTERM, "symbolic"),
        (signal.SIGHUP, "symbolic"),
        (signal.SIGINT, "symbolic"),
        # no monitor: the signal is seen in the compiled loop's own Python call
        (signal.SIGTERM, "compiled"),
    ],
)
def test_sigterm_and_sighup_stop_a_run_as_ctrl_c_does(tmp_path, signum, backend):
    out = tmp_path / "sig"
    cmd = [sys.executable, "-m", "satfault_drake.cli", "run", str(FIG3), "--out", str(out)]
    cmd += ["--set", f"backend={backend}", "--set", "duration=600"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not handler_installed(proc.pid, signal.SIGTERM):  # the run has started
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(0.5)
        proc.send_signal(signum)
        _, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 3, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert 0 < summary["t_end"] < 600  # during the simulation
    assert (out / "log.npz").is_file()
    assert stderr.strip().splitlines() == [
        line for line in stderr.strip().splitlines() if line.startswith("satfault: ")
    ]
    assert "interrupted" in stderr and str(out) in stderr


# --------------------------------------------------------------------------------------------
# Item 6: no run is unbounded by default.


def test_a_stiff_run_stops_by_itself_with_its_log(tmp_path):
    out = tmp_path / "stiff"
    start = time.perf_counter()
    proc = satfault(
        "run", FIG3, "--set", "duration=2", "--set", "controller.gains.K_s=[1e6,1e6]", "--out", out
    )
    elapsed = time.perf_counter() - start
    assert proc.returncode == 3, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "stalled"
    assert summary["t_end"] < 2
    assert "limits.stall_step_size" in proc.stderr and "hint:" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert elapsed < 120  # before: not 2 s simulated after 300 s


def test_the_default_wall_cap_is_scaled_to_the_duration(monkeypatch):
    import importlib
    import types

    from satfault_drake.scenario import load_scenario

    simulate = importlib.import_module("satfault_drake.simulate")  # the package exports a function

    scenario = load_scenario(FIG3, overrides={"duration": 0.5})
    assert simulate.wall_time_cap(scenario) == 60 + 60 * 0.5
    calls = []

    def clock() -> float:  # the wall clock jumps a day once the run has started
        calls.append(1)
        return time.perf_counter() + (86400.0 if len(calls) > 2 else 0.0)

    monkeypatch.setattr(simulate, "time", types.SimpleNamespace(perf_counter=clock))
    result = simulate.run_simulation(scenario)
    assert result.summary["status"] == "wall_clock_limit"
    assert result.summary["t_end"] < 0.5
    assert "default wall-time cap 90 s" in result.summary["reason"]
    assert "limits.max_wall_time" in result.summary["reason"]


# --------------------------------------------------------------------------------------------
# Items 10 and 16: bytes that are not UTF-8, alias bombs, oversized files and values.


@pytest.mark.parametrize("encoding", ["latin-1", "utf-16"])
def test_a_scenario_that_is_not_utf8_is_one_line(tmp_path, encoding):
    path = tmp_path / "s.yaml"
    path.write_bytes("name: café\nduration: 0.2\n".encode(encoding))
    proc = run_cmd(path, tmp_path / "o")
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, f"{path}: not UTF-8 text")
    assert not (tmp_path / "o").exists()


BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{b}: &{b} [{', '.join([f'*{a}'] * 9)}]\n" for a, b in zip("abcdefgh", "bcdefghi", strict=True)
)


def test_an_alias_bomb_scenario_is_refused_at_once_in_one_short_line(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(BOMB)
    assert path.stat().st_size < 500  # 9^9 strings once expanded
    start = time.perf_counter()
    proc = run_cmd(path, tmp_path / "o")
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, "the YAML alias *a is not allowed")
    assert len(proc.stderr) < 300 and time.perf_counter() - start < 30


def test_an_alias_in_a_set_value_is_refused(tmp_path):
    proc = satfault("run", FIG3, "--set", "initial.q=[&a 0.1, *a]", "--out", tmp_path / "o")
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, "--set", "alias *a")


def test_oversized_files_and_values_are_refused_early_with_short_excerpts(tmp_path):
    from satfault_drake.files import MAX_VALUE_CHARS, MAX_YAML_BYTES

    big = tmp_path / "big.yaml"
    big.write_text("duration: 0.2\ndescription: '" + "x" * MAX_YAML_BYTES + "'\n")
    proc = run_cmd(big, tmp_path / "o")
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, f"{big}: ", "bytes is not allowed")
    value = "[" + ",".join(["1.0"] * (MAX_VALUE_CHARS // 4 + 1)) + "]"
    proc = satfault("run", FIG3, "--set", f"initial.q={value}", "--out", tmp_path / "o")
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, "--set", f"at most {MAX_VALUE_CHARS} characters")
    assert len(proc.stderr) < 300
    # A long value under the limits is echoed as a short excerpt, not whole.
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text("name: [" + ", ".join(["abcdefgh"] * 2000) + "]\n")
    proc = run_cmd(wrong, tmp_path / "o")
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, "name: expected a string")
    assert len(proc.stderr) < 300
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------------------------
# Items 11, 12 and 17: URDFs with loops or negative masses, a corrupt regressor cache.


def _urdf_with(tmp_path: Path, old: str, new: str) -> Path:
    text = (ROOT_MODELS / "two_link.urdf").read_text()
    assert old in text
    path = tmp_path / "arm.urdf"
    path.write_text(text.replace(old, new, 1))
    return path


ROOT_MODELS = DIAGRAMS.parent / "satfault_drake" / "models"
LOOP = """  <link name="link3">
    <inertial><mass value="0.1"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
  </link>
  <joint name="joint3" type="continuous">
    <parent link="link2"/><child link="link3"/><origin xyz="1.4 0 0"/><axis xyz="0 -1 0"/>
  </joint>
  <joint name="closing" type="continuous">
    <parent link="base"/><child link="link3"/><origin xyz="1.0 0 0"/><axis xyz="0 -1 0"/>
  </joint>
</robot>"""


def test_a_closed_kinematic_loop_is_one_line(tmp_path):
    urdf = _urdf_with(tmp_path, "</robot>", LOOP)
    proc = satfault(
        "run", FIG3, *SHORT, "--set", f"robot.urdf={urdf}", "--set", "robot.regressor=from_urdf",
        "--set", "robot.end_effector_frame=link2", "--out", tmp_path / "o",
        env={**os.environ, "SATFAULT_CACHE_DIR": str(tmp_path / "cache")},
    )  # fmt: skip
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, "robot.urdf", "closed kinematic loop")
    assert not (tmp_path / "o").exists()


def test_a_negative_link_mass_is_refused(tmp_path):
    urdf = _urdf_with(tmp_path, '<mass value="0.6"/>', '<mass value="-0.6"/>')
    proc = satfault("run", FIG3, *SHORT, "--set", f"robot.urdf={urdf}", "--out", tmp_path / "o")
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, "robot.urdf", "link 'link2' has mass '-0.6'")
    assert "WARNING:drake" not in proc.stderr


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty"])
def test_a_corrupt_cache_entry_is_rebuilt_not_fatal(tmp_path, monkeypatch, damage):
    from satfault_drake import urdf_regressor
    from satfault_drake.robot import RobotModel
    from satfault_drake.scenario import load_scenario

    monkeypatch.setenv("SATFAULT_CACHE_DIR", str(tmp_path / "cache"))
    config = load_scenario(FIG3, overrides={"robot.regressor": "from_urdf"}).robot
    urdf_regressor.clear_memory_cache()
    good = RobotModel(config).theta_true
    (entry,) = (tmp_path / "cache").glob("regressor-*.npz")
    data = entry.read_bytes()
    entry.write_bytes(
        {"truncated": data[:100], "garbage": b"\x00garbage" * 50, "empty": b""}[damage]
    )
    urdf_regressor.clear_memory_cache()
    again = RobotModel(config).theta_true  # before: BadZipFile on every later run
    assert (again == good).all()
    assert entry.read_bytes() != data[:100] and len(entry.read_bytes()) > 1000  # rewritten
    urdf_regressor.clear_memory_cache()
    _, info = urdf_regressor.load_or_build(RobotModel(config).plant, urdf_content_of(config))
    assert info.from_cache


def urdf_content_of(config):
    from satfault_drake.robot import urdf_content

    return urdf_content(config)


# --------------------------------------------------------------------------------------------
# Item 13: satfault plot on a damaged log.


def test_plot_on_mismatched_log_shapes_is_one_line(tmp_path):
    import numpy as np

    run = tmp_path / "r"
    assert run_cmd(FIG3, run).returncode == 0
    log = dict(np.load(run / "log.npz"))
    log["e"] = log["e"][:5]
    np.savez(run / "log.npz", **log)
    before = tree(tmp_path)
    proc = satfault("plot", run)
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, "signal e has shape (5, 2)", "grid of 21 samples")
    assert tree(tmp_path) == before


# --------------------------------------------------------------------------------------------
# Items 18 and 19: inputs accepted that should not be.


def test_a_fault_above_the_estimates_cap_is_warned_naming_both_fields():
    from satfault_drake.checks import pre_run_warnings
    from satfault_drake.scenario import load_scenario

    scenario = load_scenario(FIG3, overrides={"actuator.delta": [0.99, 0.1]})
    (warning,) = [w for w in pre_run_warnings(scenario) if w.startswith("actuator.delta")]
    assert "controller.delta_hat_max = 0.95" in warning and "joint(s) [0]" in warning
    fine = load_scenario(FIG3, overrides={"actuator.delta": [0.9, 0.1]})
    assert not [w for w in pre_run_warnings(fine) if w.startswith("actuator.delta")]


@pytest.mark.parametrize("value", ["{}", "{law: ideal}"])
def test_a_mapping_override_dropping_fields_is_refused(tmp_path, value):
    proc = satfault("run", FIG3, *SHORT, "--set", f"controller={value}", "--out", tmp_path / "o")
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, "controller: ", "would drop", "controller.gains,")
    assert not (tmp_path / "o").exists()


def test_fields_set_one_by_one_still_work():
    from satfault_drake.scenario import load_scenario

    s = load_scenario(FIG3, overrides={"controller.law": "ideal", "actuator.delta[0]": 0.1})
    assert s.controller.law == "ideal" and s.actuator.delta[0] == 0.1
    assert s.controller.gains.K_s == load_scenario(FIG3).controller.gains.K_s


# --------------------------------------------------------------------------------------------
# Items 20 and 21: compare's summary, numpy's warnings.


def test_compare_with_atol_0_names_the_tables_worst_deviation(tmp_path):
    import numpy as np

    a = tmp_path / "a"
    assert run_cmd(FIG3, a).returncode == 0
    b = tmp_path / "b.npz"
    log = dict(np.load(a / "log.npz"))
    log["q"] = log["q"] + 1.8e-15
    log["V"] = log["V"].copy()
    log["V"][-1] = 1.3e26
    np.savez(b, **log)
    proc = satfault("compare", a, b, "--atol", "0")
    assert proc.returncode == 1
    v_row = next(line for line in proc.stdout.splitlines() if line.split()[1:2] == ["V"])
    worst = next(line for line in proc.stdout.splitlines() if line.startswith("worst:"))
    assert "1.3e+26" in v_row and worst.startswith("worst: V:") and "1.3e+26" in worst


def test_numpy_runtime_warnings_are_reported_once_in_the_summary(tmp_path):
    out = tmp_path / "w"
    proc = satfault(
        "run", FIG3, "--set", "duration=0.2", "--set", "backend=python",
        "--set", "initial.v=[1e300,1e300]", "--set", "limits.max_velocity=.inf", "--out", out,
    )  # fmt: skip
    assert proc.returncode == 3
    assert "RuntimeWarning" not in proc.stderr
    assert all(line.startswith("satfault: ") for line in proc.stderr.splitlines()), proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    found = summary["runtime_warnings"]
    assert any("overflow encountered" in w for w in found), found
    assert len(found) == len(set(found)) and all("time" in w for w in found)
