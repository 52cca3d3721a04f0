"""satfault_drake.files: atomic writes, run-folder reading, --set parsing, one-line errors."""

import io
import os
import threading

import numpy as np
import pytest

from satfault_drake import files
from satfault_drake.files import (
    BadInput,
    ProgressBar,
    RunFolderError,
    atomic_folder,
    excerpt,
    one_line,
    parse_set,
    read_log,
    write_all_atomic,
    write_atomic,
)


def test_every_bad_input_error_derives_from_bad_input():
    from satfault_drake import animate, cli, compare, plotting, scenario, sweep

    for error in (
        scenario.ScenarioError,
        sweep.SweepError,
        cli.CliError,
        compare.LogMismatchError,
        plotting.DiagramRenderError,
        animate.AnimationError,
        RunFolderError,
    ):
        assert issubclass(error, BadInput), error


def test_cli_reports_any_bad_input_as_one_line(capsys, monkeypatch):
    # A BadInput from a module the cli knows nothing about is still exit 2 and one line.
    from satfault_drake import cli

    def refuse(args):
        raise RunFolderError("somewhere: no such run folder\n(second line)")

    monkeypatch.setattr(cli.plot, "cmd_plot", refuse)
    assert cli.main(["plot", "x"]) == 2
    err = capsys.readouterr().err
    assert err == "satfault: error: somewhere: no such run folder (second line)\n"


def test_one_line_and_excerpt_cut_long_values():
    assert one_line("a\n  b\tc") == "a b c"
    long = list(range(1000))
    text = excerpt(long)
    assert len(text) <= 85 and text.startswith("[0, 1, 2") and text.endswith("998, 999]")
    assert " ... " in text
    assert excerpt("short") == "'short'"
    assert len(one_line("x " * 1000, 100)) <= 100 and one_line("y " * 300).count("y") == 300


def test_write_atomic_uses_a_fresh_temporary_name_and_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.json"
    names = []
    real = files.tempfile.mkstemp

    def spy(*args, **kwargs):
        fd, name = real(*args, **kwargs)
        names.append(name)
        return fd, name

    files.tempfile.mkstemp = spy
    try:
        write_atomic(target, "one")
        write_atomic(target, b"two")
    finally:
        files.tempfile.mkstemp = real
    assert target.read_text() == "two"
    assert len(set(names)) == 2 and all(os.path.dirname(n) == str(tmp_path) for n in names)
    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask

    def fails(f):
        f.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        write_atomic(target, fails)
    assert target.read_text() == "two"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_concurrent_atomic_writes_of_one_file_never_collide(tmp_path):
    target = tmp_path / "shared.txt"
    errors = []

    def write(k):
        try:
            for _ in range(20):
                write_atomic(target, f"writer {k}\n" * 1000)
        except Exception as e:  # a fixed temporary name makes one writer's rename fail
            errors.append(e)

    threads = [threading.Thread(target=write, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert len(set(target.read_text().splitlines())) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["shared.txt"]


def test_write_all_atomic_is_all_or_nothing(tmp_path):
    def fails(f):
        raise RuntimeError("disk full")

    target = tmp_path / "new" / "deeper"
    with pytest.raises(RuntimeError):
        write_all_atomic({target / "a": b"ok", target / "b": fails})
    assert list(tmp_path.iterdir()) == []
    assert write_all_atomic({target / "a": b"ok", target / "b": "text"}) == [
        target / "a",
        target / "b",
    ]
    assert (target / "b").read_text() == "text"


def test_atomic_folder_replaces_whole_or_not_at_all(tmp_path):
    out = tmp_path / "run"
    with atomic_folder(out) as tmp:
        (tmp / "a.txt").write_text("first")
    assert [p.name for p in out.iterdir()] == ["a.txt"]
    with pytest.raises(RuntimeError), atomic_folder(out) as tmp:
        (tmp / "b.txt").write_text("second")
        raise RuntimeError("stopped")
    assert [p.name for p in out.iterdir()] == ["a.txt"]
    with atomic_folder(out) as tmp:
        (tmp / "c.txt").write_text("third")
    assert [p.name for p in out.iterdir()] == ["c.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_read_log_refuses_what_is_not_a_log_in_one_line(tmp_path):
    with pytest.raises(RunFolderError, match="no such run folder or log file"):
        read_log(tmp_path / "nothing")
    with pytest.raises(RunFolderError, match="no log.npz in this folder"):
        read_log(tmp_path)
    (tmp_path / "log.npz").write_text("not a zip\n" * 5)
    with pytest.raises(RunFolderError, match="not a readable log.npz") as info:
        read_log(tmp_path)
    assert "\n" not in str(info.value)
    np.savez(tmp_path / "log.npz", t=np.arange(3.0))
    assert read_log(tmp_path)["t"].tolist() == [0.0, 1.0, 2.0]
    with pytest.raises(RunFolderError, match="missing signal"):
        read_log(tmp_path, ("t", "q"))


def test_parse_set_names_the_item_where_it_is():
    assert parse_set(["duration=10", "actuator.u_max=[20, 20]", "x=1e-5"]) == {
        "duration": 10,
        "actuator.u_max": [20, 20],
        "x": 1e-5,
    }
    with pytest.raises(BadInput, match=r"^--set: 'duration' is not allowed; expected FIELD"):
        parse_set(["duration"])
    with pytest.raises(BadInput, match=r"^set\[1\]: 'a=\[1' is not allowed; the value must be"):
        parse_set(["b=2", "a=[1"], where=lambda i: f"set[{i}]")


def test_progress_bar_waits_then_draws_in_place():
    screen = io.StringIO()
    bar = ProgressBar(10, lambda done, s: f"{done:g}/10", delay=0.0, stream=screen)
    bar.update(5)
    bar.update(10)
    bar.close()
    assert screen.getvalue() == f"\r[{'#' * 15}{'.' * 15}] 5/10\r[{'#' * 30}] 10/10\n"
    quiet = io.StringIO()
    late = ProgressBar(10, lambda done, s: "", delay=60.0, stream=quiet)
    late.update(5)
    late.close()
    assert quiet.getvalue() == ""


def test_the_metric_names_are_declared_with_the_metrics():
    from satfault_drake.simulate import METRICS, metric_columns, metrics

    n, w, rows = 3, 7, 5
    log = {"t": np.linspace(0, 1, rows), "e": np.ones((rows, 2)), "s": np.ones((rows, n))}
    log.update(tau_cmd=np.ones((rows, n)), tau_applied=np.ones((rows, n)))
    log.update(theta_hat=np.ones((rows, w)), delta_hat=np.ones((rows, n)), xi=np.ones((rows, n)))
    computed = metrics(log, 1.0)
    assert list(computed) == list(METRICS)
    flat = []
    for name, value in computed.items():
        flat += [f"{name}_{j}" for j in range(len(value))] if isinstance(value, list) else [name]
    assert flat == metric_columns(n, w)


def test_an_install_without_the_bundled_scenarios_is_one_line(monkeypatch):
    # An editable install made before the scenarios became package data has no such package.
    def missing(name: str) -> None:
        raise ModuleNotFoundError(f"No module named {name!r}")

    monkeypatch.setattr(files.importlib.resources, "files", missing)
    with pytest.raises(files.BadInput, match="reinstall the package"):
        files.scenario_file("fig3_proposed_sat_fault")
