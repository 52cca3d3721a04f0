"""Issue 27's hangs, signals and the command's own streams, as a hostile user meets them.

A paced run (simulator.target_realtime_rate) obeys SIGTERM, SIGHUP, SIGINT and the wall cap,
and a rate no cap allows is refused (item 3); --scheduler at a listener that never answers,
sends garbage or speaks HTTP is refused in one line within SCHEDULER_TIMEOUT_S and without a
huge allocation, and so is an unknown scheme (items 4 and 12); `satfault run` with stderr
closed, stdout on /dev/full or an ASCII encoding writes its run and exits with its outcome
(item 6); a desired path whose arithmetic overflows is refused naming its field, and Drake's
SystemExit reaches neither main silently nor an API caller (item 7); `golden --update` of a
run that stops is one line and exit 3 (item 15). Network tests listen on 127.0.0.1 only.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from conftest import DIAGRAMS, assert_one_line_error, handler_installed
from test_sweep import TINY, write_sweep

from satfault_drake.cli import main

FIG3 = DIAGRAMS / "fig3_proposed_sat_fault.yaml"
SATFAULT = [sys.executable, "-m", "satfault_drake.cli"]


# --------------------------------------------------------------------------------------------
# Item 3: a paced run ends on a signal or at the wall cap.


@pytest.mark.parametrize(
    "value, needle",
    [("1e-9", "limits.max_wall_time"), ("-1", ">= 0"), (".nan", ">= 0"), (".inf", "<= 1e+09")],
)
def test_a_rate_the_wall_cap_cannot_hold_is_one_line(tmp_path, capsys, value, needle):
    out = tmp_path / "r"
    args = ["run", str(FIG3), "--set", f"simulator.target_realtime_rate={value}", "--out", str(out)]
    assert main(args) == 2
    assert_one_line_error(capsys.readouterr().err, "simulator.target_realtime_rate", needle)
    assert not out.exists()


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_paced_run_ends_on_each_signal_with_its_log(tmp_path, signum):
    out = tmp_path / "paced"
    # 1 s simulated at 1/1000 of real time: 1000 s of wall time, within the cap given
    cmd = [*SATFAULT, "run", str(FIG3), "--out", str(out), "--set", "duration=1"]
    cmd += ["--set", "simulator.target_realtime_rate=1e-3", "--set", "limits.max_wall_time=3600"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not handler_installed(proc.pid, signal.SIGTERM):  # the run has started
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(1.0)  # (in the pacing's sleep)
        proc.send_signal(signum)
        _, stderr = proc.communicate(timeout=30)  # before: alive 488 s after SIGTERM
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 3, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert 0 < summary["t_end"] < 0.1  # paced: a few ms simulated per wall second
    assert np.load(out / "log.npz")["t"].size >= 1
    assert stderr.strip().splitlines() == [f"satfault: run interrupted at t = "
                                           f"{summary['t_end']:.4g} s: interrupted by the user "
                                           f"(log kept in {out})"]  # fmt: skip


def test_the_wall_cap_ends_a_run_paced_beyond_it(tmp_path):
    """Through the API a scenario changed after its checks can still ask for any rate: the
    cap ends the run in the pacing's wait, its log kept."""
    from satfault_drake.diagram import build_diagram
    from satfault_drake.scenario import load_scenario
    from satfault_drake.simulate import run_simulation

    scenario = load_scenario(FIG3, overrides={"duration": 1.0, "limits.max_wall_time": 1.0})
    built = build_diagram(scenario)
    built.scenario.simulator.target_realtime_rate = 1e-9  # 3e9 s of wall time per second
    start = time.monotonic()
    result = run_simulation(built.scenario, built=built, warnings=[])
    elapsed = time.monotonic() - start
    assert result.summary["status"] == "wall_clock_limit"
    assert "limits.max_wall_time = 1 s" in result.summary["reason"]
    assert 0.99 <= result.summary["wall_s"] and elapsed < 10  # before: never
    assert 0 < result.summary["t_end"] < 1e-3
    assert result.log["t"].size >= 1


def test_a_paced_run_takes_its_time_and_logs_the_unpaced_run(tmp_path):
    from satfault_drake.scenario import load_scenario
    from satfault_drake.simulate import run_simulation

    fast = run_simulation(load_scenario(FIG3, overrides={"duration": 0.1}))
    rate = 0.5
    paced = run_simulation(
        load_scenario(FIG3, overrides={"duration": 0.1, "simulator.target_realtime_rate": rate})
    )
    assert paced.summary["status"] == fast.summary["status"] == "completed"
    assert paced.summary["wall_s"] >= 0.1 / rate - 2e-3  # (at most PACE_AHEAD_S ahead)
    assert paced.summary["realtime_factor"] <= rate * 1.01
    for name, values in fast.log.items():  # the pacing waits, it does not step differently
        assert np.array_equal(paced.log[name], values), name


# --------------------------------------------------------------------------------------------
# Items 4 and 12: a scheduler that never answers, or speaks another protocol.


@contextmanager
def listener(answer: bytes | None) -> Iterator[str]:
    """A loopback listener that accepts and sends ``answer`` (None: nothing), never more;
    its thread is stopped (the socket closed, the thread joined) on the way out."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.2)
    stop, accepted = threading.Event(), []

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            accepted.append(conn)
            if answer is not None:
                conn.sendall(answer)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    finally:
        stop.set()
        thread.join(timeout=5)
        assert not thread.is_alive()
        for conn in accepted:
            conn.close()
        server.close()


def dask_handshake() -> bytes:
    """A Dask scheduler's first message on a new connection (its handshake), as the wire
    holds it: the total length, the frames' prelude, the msgpack frames."""
    from distributed.protocol import dumps
    from distributed.protocol.utils import pack_frames_prelude

    info = {"compression": None, "python": (3, 11, 0), "pickle-protocol": 5}
    frames = [bytes(f) for f in dumps(info)]
    body = pack_frames_prelude(frames) + b"".join(frames)
    return struct.pack("Q", len(body)) + body


@pytest.mark.parametrize(
    "answer, needle",
    [
        (None, "no answer within 2 s"),  # accepts, never answers: the hang
        (dask_handshake(), "no answer within 2 s"),  # a handshake, then silence
    ],
    ids=["silent", "handshake-then-silent"],
)
def test_a_scheduler_that_does_not_answer_is_refused_within_the_limit(monkeypatch, answer, needle):
    from satfault_drake.sweep import executors
    from satfault_drake.sweep.config import SweepError

    monkeypatch.setattr(executors, "SCHEDULER_TIMEOUT_S", 2.0)  # (10 s: the same, later)
    with listener(answer) as address:
        start = time.monotonic()
        with pytest.raises(SweepError, match=needle) as caught:
            executors.dask_client(address)
        elapsed = time.monotonic() - start
    assert str(caught.value).startswith(f"--scheduler {address}: ")
    assert "\n" not in str(caught.value)
    assert 2.0 <= elapsed < 3.5  # every phase within the limit (before: past 200 s)


@pytest.mark.parametrize(
    "answer",
    [
        b"\xff" * 64,  # the garbage: distributed allocated 3 EiB for its length
        b"HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\nhi",
        struct.pack("Q", 64) + b"\x05" + b"\x00" * 63,  # a sane length, then no frames
        struct.pack("Q", 4 << 30) + b"\x00" * 64,  # 4 GiB announced: one Dask would allocate
    ],
    ids=["garbage", "http", "no-frames", "4GiB-announced"],
)
def test_a_peer_that_is_not_a_dask_scheduler_is_one_line_and_exit_2(tmp_path, capsys, answer):
    path = write_sweep(tmp_path / "in", TINY)
    out = tmp_path / "out"
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # [KiB]
    with listener(answer) as address:
        start = time.monotonic()
        assert main(["sweep", str(path), "--out", str(out), "--scheduler", address]) == 2
        elapsed = time.monotonic() - start
    assert_one_line_error(capsys.readouterr().err, f"--scheduler {address}", "not a Dask handshake")
    assert elapsed < 5  # refused on the first bytes, not at the limit
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 100_000  # no 3 EiB
    assert not out.exists()


@pytest.mark.parametrize(
    "address, needle",
    [
        ("http://127.0.0.1:8786", "the scheme 'http' is not allowed; allowed: tcp://HOST:PORT"),
        ("ws2://x", "the scheme 'ws2' is not allowed"),
        ("tcp://127.0.0.1:99999", "the port 99999 is not allowed"),
        ("tcp://:8786", "no HOST:PORT"),
    ],
)
def test_a_scheduler_address_is_checked_before_connecting(tmp_path, capsys, address, needle):
    path = write_sweep(tmp_path / "in", TINY)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--scheduler", address]) == 2
    assert_one_line_error(capsys.readouterr().err, f"--scheduler {address}: ", needle)
    assert not out.exists()


def test_a_real_scheduler_passes_the_probe():
    import distributed

    from satfault_drake.sweep.executors import dask_client

    with distributed.LocalCluster(
        n_workers=0, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        client, own = dask_client(cluster.scheduler_address)
        try:
            assert own and client.scheduler_info()["address"] == cluster.scheduler_address
        finally:
            client.close()


# --------------------------------------------------------------------------------------------
# Item 6: the command's own streams closed, full or ASCII.


def _run_with_streams(tmp_path: Path, shell_redirect: str, env: dict | None = None, *extra: str):
    out = tmp_path / "run"
    cmd = [*SATFAULT, "run", str(FIG3), "--set", "duration=0.1", "--out", str(out), *extra]
    proc = subprocess.run(
        ["sh", "-c", f'exec "$@" {shell_redirect}', "sh", *cmd],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, **(env or {})},
    )
    return proc, out


STOP = ("--set", "limits.max_velocity=1e-3")  # (a run that diverges at once)


@pytest.mark.parametrize(
    "redirect, env, extra, status",
    [
        ("2>&-", None, (), 0),
        (">/dev/full", None, (), 0),
        ("", {"PYTHONIOENCODING": "ascii"}, STOP, 3),
    ],
    ids=["stderr-closed", "stdout-full", "ascii-stopped"],
)
def test_a_run_is_written_and_exits_with_its_outcome_whatever_its_streams(
    tmp_path, redirect, env, extra, status
):
    proc, out = _run_with_streams(tmp_path, redirect, env, *extra)
    assert proc.returncode == status, proc.stderr  # before: 1, 2, and a traceback after the run
    assert sorted(p.name for p in out.iterdir()) == ["log.npz", "scenario.yaml", "summary.json"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == ("completed" if status == 0 else "diverged")
    assert "Traceback" not in proc.stderr
    if redirect == "2>&-":
        assert proc.stderr == "" and str(out) in proc.stdout
    if env:  # the one line of the stop, its q̇ escaped
        assert proc.stderr.startswith("satfault: run diverged") and "q\\u0307" in proc.stderr
        assert len(proc.stderr.splitlines()) == 1


# --------------------------------------------------------------------------------------------
# Item 7: a path beyond the arithmetic; Drake's SystemExit.


@pytest.mark.parametrize(
    "setting, field",
    [
        ("trajectory.amplitude=1e308", "trajectory.amplitude"),
        ("trajectory.center=[1e308,1]", "trajectory.center"),
        ("trajectory.frequency=1e308", "trajectory.frequency"),
        ("trajectory.rate=[1e300,0]", "trajectory.rate"),
    ],
)
def test_a_desired_path_beyond_the_arithmetic_is_one_line(tmp_path, capsys, setting, field):
    out = tmp_path / "r"
    assert main(["run", str(FIG3), "--set", setting, "--out", str(out)]) == 2  # before: silent
    # (refused by the field's own range, which keeps the path and its squares finite)
    assert_one_line_error(capsys.readouterr().err, f"{field}: ", "is not allowed")
    assert not out.exists()


def test_drakes_failed_checks_reach_no_api_caller_as_system_exit():
    from satfault_drake.robot import RobotModel
    from satfault_drake.scenario import ScenarioError, load_scenario
    from satfault_drake.simulate import run_simulation

    scenario = load_scenario(FIG3, overrides={"duration": 0.05})
    with pytest.raises(ValueError, match="not finite"):  # before: SystemExit
        RobotModel(scenario.robot).gravity(np.array([np.nan, 0.0]))
    scenario.trajectory.amplitude = [1e308, 1e308]  # (set after loading)
    # before: SystemExit from the pre-run checks' IK; now the field is checked again
    with pytest.raises(ScenarioError, match="trajectory.amplitude"):
        run_simulation(scenario)


def test_main_prints_a_line_for_a_system_exit_with_a_message(capsys, monkeypatch):
    from satfault_drake import cli

    def drake_failure(args: object) -> int:
        raise SystemExit("Failure at x.h:1 in SetPositions(): condition 'AllFinite(q)' failed.")

    monkeypatch.setattr(cli.run, "cmd_run", drake_failure)
    assert main(["run", str(FIG3)]) == 2
    assert_one_line_error(capsys.readouterr().err, "AllFinite(q)")


# --------------------------------------------------------------------------------------------
# Item 15: golden --update of a run that stops.


def test_golden_update_of_a_stopping_run_is_one_line_and_exit_3(tmp_path, capsys):
    diagrams, goldens = tmp_path / "diagrams", tmp_path / "golden"
    diagrams.mkdir()
    goldens.mkdir()
    text = FIG3.read_text().replace("duration: 30.0", "duration: 0.3")
    assert "duration: 0.3" in text and "\nlimits:" not in text
    (diagrams / "stops.yaml").write_text(text + "limits:\n  max_velocity: 0.001\n")
    args = ["golden", "stops", "--update", "--diagrams", str(diagrams)]
    assert main([*args, "--golden-dir", str(goldens)]) == 3  # before: 1, "differences"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("satfault: golden stops: the run diverged at t = ")
    assert "golden is not written" in err[0] and "Traceback" not in err[0]
    assert list(goldens.iterdir()) == []
