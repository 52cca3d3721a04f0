"""The scenario's closed loop as two processes over LCM (satfault device, satfault control).

Loopback only: each test's LCM URL is ``udpm://239.255.76.67:PORT?ttl=0`` with a port and
channels of its own (no crosstalk between tests or workers). Every process a test starts is
stopped by its PID within a time limit. The real-time tests hold the processes to correctness
and counting, not to timing percentiles (those are `satfault bench`'s, on an idle machine).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from satfault_drake.device.messages import (
    command_message,
    read_command,
    read_status,
    status_message,
)
from satfault_drake.device.pacing import Pacer, application_time
from satfault_drake.files import parse_set
from satfault_drake.scenario import load_scenario
from satfault_drake.simulate import run_simulation

pytestmark = pytest.mark.xdist_group("device")  # one worker: the real-time runs take turns

SCENARIO = "fig3_proposed_sat_fault_1khz"
DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
T = 1e-3
# The longest a started process may take (startup, run, writing its folder) [s].
PROCESS_LIMIT = 120.0


def _port(index: int) -> int:
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    return 7760 + 20 * int(worker[2:] or 0) + index


class Link:
    """One test's bus: its URL, its channels, and the --set options that name them."""

    def __init__(self, index: int) -> None:
        self.url = f"udpm://239.255.76.67:{_port(index)}?ttl=0"
        tag = f"{os.getpid()}_{index}"
        self.status, self.command = f"ST_{tag}", f"CMD_{tag}"
        self.sets = [
            f"device.status_channel={self.status}",
            f"device.command_channel={self.command}",
        ]


def start(role: str, out: Path, link: Link, *sets: str, lockstep: bool = False, scenario=SCENARIO):
    """`satfault ROLE SCENARIO` as a subprocess on the test's bus."""
    args = [sys.executable, "-m", "satfault_drake", role, str(scenario), "--lcm", link.url]
    args += ["--out", str(out), *(a for s in (*link.sets, *sets) for a in ("--set", s))]
    args += ["--lockstep"] if lockstep else []
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(process, limit: float = PROCESS_LIMIT) -> tuple[int, str]:
    """Waits for the process (killed by its PID past ``limit``); its exit status and stderr."""
    try:
        _, err = process.communicate(timeout=limit)
    except subprocess.TimeoutExpired:
        os.kill(process.pid, signal.SIGKILL)
        _, err = process.communicate(timeout=10)
        pytest.fail(f"pid {process.pid} still running after {limit} s: {err[-2000:]}")
    return process.returncode, err


def stop_all(*processes) -> None:
    for p in processes:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGKILL)
            p.communicate(timeout=10)


def summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def wait_for_status(link: Link, at_least: float, limit: float = 60.0) -> float:
    """Listens on the test's bus until a status of utime >= ``at_least`` [s]; its time."""
    lcm = DrakeLcm(link.url)
    seen: list[int] = []
    lcm.Subscribe(link.status, lambda data: seen.append(read_status(data, 2).utime))
    deadline = time.monotonic() + limit
    while not seen or seen[-1] < at_least * 1e6:
        lcm.HandleSubscriptions(10)
        assert time.monotonic() < deadline, f"no status of t >= {at_least} s in {limit} s"
    return seen[-1] * 1e-6


def offline(*sets: str) -> dict[str, np.ndarray]:
    return run_simulation(load_scenario(SCENARIO, overrides=parse_set(list(sets)))).log


def mean_e_tail(log: dict[str, np.ndarray], tail_s: float) -> float:
    e = np.linalg.norm(log["e"], axis=1)
    return float(e[log["t"] >= log["t"][-1] - tail_s].mean())


def at_times(log, t: np.ndarray) -> np.ndarray:
    """The index of each time of ``t`` in the log's (per-tick) times."""
    index = np.searchsorted(log["t"], t - 1e-9)
    assert np.allclose(log["t"][index], t, atol=1e-12)
    return index


def test_lockstep_equals_the_offline_sampled_data_simulation(tmp_path):
    """--lockstep on both sides is the sampled-data loop (zero-order hold at the period): the
    device's true q equals the offline run's within 1e-6 rad over 10 s.

    The tolerance: the device half integrates the same plant, with the same integrator and
    accuracy, over the same periods, holding the same torques, so the two differ only where
    the integrators' steps do (here they do not: the difference measured is 0). 1e-6 rad is
    far below what a one-period shift of the command gives, which the test checks too: the
    comparison tells the lockstep loop from the real-time one (delay_periods: 1)."""
    link = Link(0)
    dev_out, ctl_out = tmp_path / "device", tmp_path / "control"
    device = start("device", dev_out, link, "duration=10", lockstep=True)
    control = start("control", ctl_out, link, "duration=10", "backend=fused", lockstep=True)
    try:
        assert finish(control)[0] == 0
        code, err = finish(device)
        assert code == 0, err
    finally:
        stop_all(device, control)
    dev = dict(np.load(dev_out / "log.npz"))
    off = offline("duration=10", "backend=fused")
    index = at_times(dev, off["t"])
    dq = np.abs(dev["q"][index] - off["q"]).max()
    assert dq <= 1e-6, dq
    # the controller's log (the statuses it saw) is the offline loop's, signal by signal
    ctl = dict(np.load(ctl_out / "log.npz"))
    for name in ("q", "v", "e", "tau_cmd", "theta_hat", "delta_hat", "xi", "V"):
        assert np.abs(ctl[name] - off[name]).max() <= 1e-6, name
    assert summary(ctl_out)["status"] == summary(dev_out)["status"] == "completed"
    # each command applied from the tick of the status it answers: the zero-order hold
    messages = dict(np.load(dev_out / "messages.npz"))
    applied = np.isfinite(messages["command_applied_t"])
    assert applied.sum() == dev["t"].size  # (one a tick, the status of t = 10 s's too)
    assert np.allclose(
        messages["command_applied_t"][applied],
        messages["command_utime"][applied] * 1e-6,
        rtol=0,
        atol=1e-12,
    )
    # a command one period late (the real-time loop's) is far outside the tolerance
    late = offline("duration=2", "actuation.delay_periods=1")
    index = at_times(dev, late["t"])
    assert np.abs(dev["q"][index] - late["q"]).max() > 1e3 * 1e-6


def test_lockstep_with_the_devices_encoders_and_friction_equals_the_offline_run(tmp_path):
    """The Touch with its encoders' quantization, velocity filter and joint friction (the
    device's effects, in the device process): lockstep equals the offline run, the arm's true
    q and the controller's commands and estimates alike; the controller's q is the encoders'
    (within half a count of the true one)."""
    import yaml

    data = yaml.safe_load((DIAGRAMS / "touch_proposed_hardware.yaml").read_text())
    data.pop("actuation")  # (the two processes' delay is their own)
    scenario = tmp_path / "touch.yaml"
    scenario.write_text(yaml.safe_dump(data))
    link = Link(7)
    dev_out, ctl_out = tmp_path / "device", tmp_path / "control"
    sets = ("duration=0.1", "backend=fused")
    device = start("device", dev_out, link, *sets, lockstep=True, scenario=scenario)
    control = start("control", ctl_out, link, *sets, lockstep=True, scenario=scenario)
    try:
        assert finish(control)[0] == 0
        assert finish(device)[0] == 0
    finally:
        stop_all(device, control)
    off = run_simulation(
        load_scenario(scenario, overrides={"duration": 0.1, "backend": "fused"})
    ).log
    dev, ctl = dict(np.load(dev_out / "log.npz")), dict(np.load(ctl_out / "log.npz"))
    assert np.abs(dev["q"][at_times(dev, off["t"])] - off["q"]).max() <= 1e-6
    for name in ("tau_cmd", "theta_hat", "delta_hat", "xi"):
        assert np.abs(ctl[name] - off[name]).max() <= 1e-6, name
    step = 2 * np.pi / np.array(data["sensing"]["counts_per_revolution"])
    assert np.all(np.abs(ctl["q"] - off["q"]) <= step / 2 + 1e-12)
    assert np.abs(ctl["q"] - off["q"]).max() > 0  # (the encoders' q, not the true one)


def replay_switches(log, messages, scenario, limit: int):
    """The periods of the device's log in which one command applied strictly within the period
    (and none at its end), the two applied torques differing: for each, the period, the switch
    time and the largest |Δv| at the period's end between the log and the arm integrated from
    the log's state at the period's start (the device half, in this process) with the switch
    at that time, at the period's start and at its end."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from satfault_drake.diagram import build_diagram

    built = build_diagram(scenario, half="device")
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    root = simulator.get_mutable_context()
    context = built.diagram.GetMyMutableContextFromRoot(root)
    plant_context = built.plant.GetMyMutableContextFromRoot(root)
    port = built.diagram.GetInputPort("tau_cmd")

    def v_end(k: int, switch: float) -> np.ndarray:
        root.SetTime(log["t"][k])
        built.plant.SetPositions(plant_context, log["q"][k])
        built.plant.SetVelocities(plant_context, log["v"][k])
        port.FixValue(context, log["tau_cmd"][k])
        simulator.Initialize()
        if switch > log["t"][k] + 1e-12:
            simulator.AdvanceTo(switch)
        port.FixValue(context, log["tau_cmd"][k + 1])
        simulator.AdvanceTo(log["t"][k + 1])
        return built.plant.GetVelocities(plant_context)

    applied = messages["command_applied_t"][np.isfinite(messages["command_applied_t"])]
    period = np.floor(applied / T + 1e-9).astype(int)
    per_period = np.bincount(period, minlength=log["t"].size + 1)
    on_tick = np.isclose(applied / T, np.round(applied / T), rtol=0, atol=1e-6)
    found = 0
    for s_k, k in zip(applied[~on_tick], period[~on_tick], strict=True):
        if (
            k + 1 >= log["t"].size
            or per_period[k] != 1
            or per_period[k + 1]
            and np.any(np.isclose(applied, (k + 1) * T, rtol=0, atol=1e-9))
        ):
            continue  # (another switch in the period, or one at its end)
        if not (log["mode"][k] == 2 == log["mode"][k + 1]):
            continue  # (zero torque on a stale command)
        if np.abs(log["tau_applied"][k + 1] - log["tau_applied"][k]).max() < 1e-3:
            continue  # (the two torques alike, or both saturated: no switch to tell)
        errors = {
            name: float(np.abs(v_end(k, t) - log["v"][k + 1]).max())
            for name, t in (("at_arrival", s_k), ("at_t_k", k * T), ("at_t_k+1", (k + 1) * T))
        }
        yield int(k), float(s_k), errors
        found += 1
        if found >= limit:
            return


def test_a_real_time_run_of_the_1khz_scenario_tracks(tmp_path):
    """5 s in real time: both complete; the device applies sat((1 − δ) τᵖ) of the command it
    holds, a command only after the status it answers, zero torque on every stale tick, and
    the counts agree; the loop tracks within 2x the offline run with the command one period
    late (``actuation.delay_periods: 1``, the real-time loop's hold) while the machine gives
    the two processes their periods. A machine that does not (a stale command, a late tick)
    makes the device stop the arm, and the test then holds it to that."""
    link = Link(1)
    dev_out, ctl_out = tmp_path / "device", tmp_path / "control"
    # (a loaded machine may pause a process for a while: the controller waits 1 s for a status)
    sets = ("duration=5", "device.status_timeout_periods=1000")
    device = start("device", dev_out, link, *sets)
    control = start("control", ctl_out, link, *sets, "backend=fused")
    try:
        code, err = finish(control)
        assert code == 0, err
        assert finish(device)[0] == 0
    finally:
        stop_all(device, control)
    ctl, dev = summary(ctl_out), summary(dev_out)
    assert ctl["status"] == dev["status"] == "completed"
    log = dict(np.load(dev_out / "log.npz"))
    scenario = load_scenario(SCENARIO)
    u_max, delta = np.array(scenario.actuator.u_max), np.array(scenario.actuator.delta)
    expected = np.clip((1 - delta) * log["tau_cmd"], -u_max, u_max)
    assert np.abs(log["tau_applied"] - expected).max() <= 1e-12
    assert log["t"][-1] == pytest.approx(5.0)
    running = log["mode"] != 1
    assert np.all(log["command_age"][running][1:] >= T - 1e-9)  # answered statuses only
    stopped = log["mode"] == 4
    assert np.all(log["tau_cmd"][stopped] == 0.0)
    assert dev["counts"]["stale_periods"] == int(stopped.sum())
    # every command the device received was sent, every status the controller saw was sent
    counts = dev["counts"]
    assert 0 < counts["commands_received"] <= ctl["counts"]["commands_sent"]
    assert 0 < ctl["counts"]["statuses_received"] <= counts["statuses_sent"]
    timing = ctl["timing"]
    assert timing["compute_us"]["count"] == (
        ctl["counts"]["statuses_received"] - ctl["counts"]["statuses_skipped"]
    )
    assert 0 < timing["loop_period_us"]["p50"] <= timing["loop_period_us"]["p99"]
    assert timing["compute_cpu_us"]["count"] == timing["compute_us"]["count"]
    # a command applies when it arrives: after the status it answers, never before the
    # device time it arrived at unless the device was behind (then from the tick it is
    # integrating to); the held torque at each tick is the last command applied by then
    messages = dict(np.load(dev_out / "messages.npz"))
    good = (messages["command_utime"] >= 0) & np.isfinite(messages["command_applied_t"])
    applied_t = messages["command_applied_t"][good]
    arrived_t = messages["command_t"][good]
    status_t = messages["command_utime"][good] * 1e-6
    handshake = status_t == 0.0  # (the first status, answered before the run's clock starts)
    assert np.all(applied_t[~handshake] > status_t[~handshake]) and handshake.any()
    on_tick = np.isclose(applied_t / T, np.round(applied_t / T), rtol=0, atol=1e-6)
    assert np.all((applied_t >= arrived_t - 1e-9) | on_tick)
    if dev["timing"]["on_time_fraction"] >= 0.9:  # the machine gave the device its periods
        assert np.mean(~on_tick) > 0.5  # most within the period, as they came
    # the arm under a command switched within a period: the device's logged state at the
    # period's end is the arm integrated from its state at the period's start, the held
    # torque switching at the recorded time, and not switching at either tick
    checked = 0
    for k, s_k, errors in replay_switches(log, messages, scenario, limit=20):
        assert errors["at_arrival"] <= 1e-9, (k, s_k, errors)
        assert min(errors["at_t_k"], errors["at_t_k+1"]) > 1e2 * max(errors["at_arrival"], 1e-9)
        checked += 1
    assert checked > 0 or dev["timing"]["on_time_fraction"] < 0.9
    late = offline("duration=5", "actuation.delay_periods=1")
    tail = ctl["metrics"]["tail_s"]
    if stopped.any() or dev["timing"]["on_time_fraction"] < 0.9:  # the machine fell behind
        assert dev["stale_events"] or counts["commands_received"] < ctl["counts"]["commands_sent"]
    else:
        assert ctl["metrics"]["mean_e_tail"] <= 2 * mean_e_tail(late, tail)


def test_controller_killed_the_device_applies_zero_torque_within_5_periods(tmp_path):
    link = Link(2)
    dev_out, ctl_out = tmp_path / "device", tmp_path / "control"
    sets = ("duration=2.5", "device.status_timeout_periods=1000")
    device = start("device", dev_out, link, *sets)
    control = start("control", ctl_out, link, *sets)
    try:
        wait_for_status(link, 0.5)
        os.kill(control.pid, signal.SIGKILL)
        control.communicate(timeout=10)
        code, err = finish(device)
        assert code == 0, err
    finally:
        stop_all(device, control)
    s = summary(dev_out)
    assert s["status"] == "completed"
    assert s["stale_events"], s
    event = s["stale_events"][-1]
    assert event["periods_since_last_command"] <= 5
    log = dict(np.load(dev_out / "log.npz"))
    after = log["t"] >= event["t"] - 1e-12
    assert np.all(log["tau_applied"][after] == 0.0)
    assert np.all(log["mode"][after] == 4)  # MODE_STOPPED
    # the rule at every tick (a loaded machine may have made commands stale before): a
    # command older than command_timeout_periods (3) is zero torque, counted
    stale = log["command_age"] > 3.5 * T
    assert np.array_equal(stale, log["mode"] == 4)
    assert np.all(log["tau_applied"][stale] == 0.0)
    assert s["counts"]["stale_periods"] == int(stale.sum())


def test_a_device_paused_past_its_ticks_catches_up_without_sending_their_statuses(tmp_path):
    """The device stopped (SIGSTOP) for 0.3 s, 300 periods: on resuming, the ticks more than a
    period late send no status (counted), every tick is still integrated and logged, the arm
    is stopped on the stale command, and the device's schedule is the wall clock again (a
    status for a time past the pause comes)."""
    link = Link(8)
    dev_out, ctl_out = tmp_path / "device", tmp_path / "control"
    # (the controller waits 5 s for a status: a loaded machine slows the device's catching up)
    sets = ("duration=2.5", "device.status_timeout_periods=5000")
    device = start("device", dev_out, link, *sets)
    control = start("control", ctl_out, link, *sets)
    try:
        t_pause = wait_for_status(link, 0.5)
        os.kill(device.pid, signal.SIGSTOP)
        time.sleep(0.3)
        os.kill(device.pid, signal.SIGCONT)
        assert wait_for_status(link, t_pause + 0.5) > t_pause + 0.3
        code, err = finish(control)
        assert code == 0, err
        assert finish(device)[0] == 0
    finally:
        stop_all(device, control)
    dev, ctl = summary(dev_out), summary(ctl_out)
    assert dev["status"] == ctl["status"] == "completed"
    skipped = dev["counts"]["statuses_skipped_late"]
    assert 100 <= skipped <= 2500
    assert ctl["counts"]["statuses_lost"] >= skipped  # (never sent: the controller saw gaps)
    log = dict(np.load(dev_out / "log.npz"))
    assert np.allclose(np.diff(log["t"]), T, rtol=0, atol=1e-9) and log["t"][-1] == 2.5
    assert dev["stale_events"] and np.all(log["tau_applied"][log["mode"] == 4] == 0.0)
    assert dev["timing"]["tick_lateness_us"]["max"] >= 0.2e6  # (the pause)


def test_device_killed_the_controller_stops_lost_device_with_its_log(tmp_path):
    link = Link(3)
    dev_out, ctl_out = tmp_path / "device", tmp_path / "control"
    listener = DrakeLcm(link.url)
    commands: list[np.ndarray] = []
    listener.Subscribe(link.command, lambda data: commands.append(read_command(data, 2).tau))
    sets = ("duration=5", "device.status_timeout_periods=200")
    device = start("device", dev_out, link, *sets)
    control = start("control", ctl_out, link, *sets)
    try:
        t_kill = wait_for_status(link, 0.5)
        os.kill(device.pid, signal.SIGKILL)
        device.communicate(timeout=10)
        deadline = time.monotonic() + PROCESS_LIMIT
        while control.poll() is None and time.monotonic() < deadline:
            listener.HandleSubscriptions(10)  # (the socket's buffer drained as they come)
        code, err = finish(control)
        assert code == 3, err
        assert "lost_device" in err and "Traceback" not in err
        while listener.HandleSubscriptions(50):
            pass
    finally:
        stop_all(device, control)
    s = summary(ctl_out)
    assert s["status"] == "lost_device"
    log = dict(np.load(ctl_out / "log.npz"))
    # its log up to the last status it answered, none after the device died (the test saw
    # the status of t_kill just before the kill)
    assert 0 < log["t"][-1] <= s["t_end"] <= t_kill + 0.5
    assert log["q"].shape == (log["t"].size, 2) and np.isfinite(log["q"]).all()
    assert commands and np.all(commands[-1] == 0.0)  # its last word: zero torque


def test_dropped_and_delayed_messages_are_counted_and_tracking_stays_bounded(tmp_path):
    """5 % of the messages dropped each way and 2 ms added to every command: the device
    counts both, the controller counts the statuses it lost (the device's drops), and the loop
    tracks worse than the offline one but stays bounded."""
    link = Link(4)
    dev_out, ctl_out = tmp_path / "device", tmp_path / "control"
    sets = (
        "duration=3",
        "device.status_timeout_periods=1000",
        "device.command_timeout_periods=20",
        "device.faults.drop_fraction=0.05",
        "device.faults.delay=0.002",
    )
    device = start("device", dev_out, link, *sets)
    control = start("control", ctl_out, link, *sets)
    try:
        code, err = finish(control)
        assert code == 0, err
        assert finish(device)[0] == 0
    finally:
        stop_all(device, control)
    dev, ctl = summary(dev_out), summary(ctl_out)
    counts = dev["counts"]
    sent = counts["statuses_sent"] + counts["statuses_dropped"]
    assert 0.02 * sent <= counts["statuses_dropped"] <= 0.09 * sent
    received = counts["commands_received"]
    assert 0.02 * received <= counts["commands_dropped"] <= 0.09 * received
    assert counts["commands_delayed"] == received - counts["commands_dropped"]
    # the controller lost at least the statuses the device dropped in the run (not in the
    # handshake's or the end's repeats), and more when it was too slow for a period
    assert counts["statuses_dropped_running"] > 0
    assert ctl["counts"]["statuses_lost"] >= counts["statuses_dropped_running"] - 1
    messages = dict(np.load(dev_out / "messages.npz"))
    assert messages["command_wall"].size == received
    log = dict(np.load(dev_out / "log.npz"))
    ran = log["mode"] != 1  # after the first command
    assert np.median(log["command_age"][ran]) >= 2 * T  # the 2 ms the device added
    # degraded: worse than the offline loop; bounded: the saturated torque keeps the arm's
    # state finite and its speed far below the run guard's limit (the offline run's peak is
    # a few rad/s)
    off = offline("duration=3")
    tail = ctl["metrics"]["tail_s"]
    assert ctl["metrics"]["mean_e_tail"] > mean_e_tail(off, tail)
    assert np.isfinite(log["q"]).all() and np.abs(log["v"]).max() < 100.0
    assert ctl["status"] == dev["status"] == "completed"


def test_malformed_wrong_size_and_nan_commands_are_counted_and_refused(tmp_path):
    """The test plays a hostile controller: garbage bytes, a 3-joint command, a NaN torque,
    a status-channel message on the command channel; then good commands. The device refuses
    and counts each (NaN: zero torque, logged), and never prints a traceback."""
    link = Link(5)
    dev_out = tmp_path / "device"
    device = start("device", dev_out, link, "duration=0.3", "device.command_timeout_periods=1000")
    lcm = DrakeLcm(link.url)
    statuses: list[int] = []
    lcm.Subscribe(link.status, lambda data: statuses.append(read_status(data, 2).utime))
    try:
        deadline = time.monotonic() + 60
        while not statuses:  # the device's handshake
            lcm.HandleSubscriptions(10)
            assert time.monotonic() < deadline
        for data in (
            b"\x00garbage",
            command_message(0, np.zeros(3)),
            status_message(0, np.zeros(4), np.zeros(2), np.zeros(2), 1.0, 2, 0.0),
        ):  # (a bus's subscription keeps one message between two handlings: spaced out)
            lcm.Publish(link.command, data)
            time.sleep(0.02)
        lcm.Publish(link.command, command_message(0, np.array([1.0, 2.0])))  # starts the run
        time.sleep(0.05)
        lcm.Publish(link.command, command_message(0, np.array([np.nan, 1.0])))
        time.sleep(0.05)
        lcm.Publish(link.command, command_message(int(0.1e6), np.array([3.0, 4.0])))
        code, err = finish(device)
    finally:
        stop_all(device)
    assert code == 0, err
    assert "Traceback" not in err
    s = summary(dev_out)
    refused = s["counts"]["commands_refused"]
    assert refused["malformed"] == 2  # the garbage and the status (not a command's fingerprint)
    assert refused["wrong_joint_count"] == 1
    assert refused["non_finite"] == 1
    assert len(s["non_finite_commands"]) == 1
    log = dict(np.load(dev_out / "log.npz"))
    t_nan = s["non_finite_commands"][0]["t"]
    nan_ticks = (log["t"] >= t_nan) & (log["tau_cmd"][:, 1] != 4.0)
    assert nan_ticks.any() and np.all(log["tau_cmd"][nan_ticks] == 0.0)
    assert np.all(np.isfinite(log["tau_applied"]))
    assert np.all(log["tau_cmd"][log["t"] < t_nan - 2 * T][1:] == [1.0, 2.0])


def test_hostile_statuses_are_refused_and_sigterm_sends_zero_torque_keeping_the_log(tmp_path):
    """The test plays a hostile device: garbage, a 3-joint status, a NaN position; the
    controller refuses and counts each after answering the good one. SIGTERM then stops it
    `interrupted`: a zero-torque command first, its log kept."""
    link = Link(6)
    ctl_out = tmp_path / "control"
    control = start("control", ctl_out, link, "device.status_timeout_periods=10000")
    lcm = DrakeLcm(link.url)
    answered: list = []
    lcm.Subscribe(link.command, lambda data: answered.append(read_command(data, 2)))
    good = status_message(0, np.array([-0.15, 1.5, 0, 0]), np.zeros(2), np.zeros(2), 0, 1, 0)
    try:
        deadline = time.monotonic() + 60
        while not answered:  # until the controller is up and answers the first status
            lcm.Publish(link.status, good)
            lcm.HandleSubscriptions(20)
            assert time.monotonic() < deadline
        for data in (
            b"\x01\x02",
            status_message(1000, np.zeros(6), np.zeros(3), np.zeros(3), 0, 2, 0),
            status_message(1000, np.array([np.nan, 0, 0, 0]), np.zeros(2), np.zeros(2), 0, 2, 0),
        ):  # (spaced out, as above)
            lcm.Publish(link.status, data)
            time.sleep(0.02)
        time.sleep(0.2)
        while lcm.HandleSubscriptions(10):
            pass
        before = len(answered)
        os.kill(control.pid, signal.SIGTERM)
        deadline = time.monotonic() + PROCESS_LIMIT
        while control.poll() is None and time.monotonic() < deadline:
            lcm.HandleSubscriptions(10)
        code, err = finish(control)
        lcm.HandleSubscriptions(50)
    finally:
        stop_all(control)
    assert code == 3 and "Traceback" not in err, err
    s = summary(ctl_out)
    assert s["status"] == "interrupted"
    assert s["counts"]["statuses_refused"] == {
        "malformed": 1,
        "wrong_joint_count": 1,
        "non_finite": 1,
        "wrong_mode": 0,
    }
    assert len(answered) == before + 1 and np.all(answered[-1].tau == 0.0)
    assert answered[-1].utime == 0  # (answering the last good status)
    log = dict(np.load(ctl_out / "log.npz"))
    assert log["t"].size == 1 and log["t"][0] == 0.0


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["device", "ideal"], ["time_model.kind", "sampled"]),
        (["control", SCENARIO, "--set", "actuation.delay_periods=1"], ["actuation"]),
        (["device", SCENARIO, "--lockstep", "--set", "device.faults.delay=0.002"], ["lockstep"]),
        (["control", SCENARIO, "--set", "device.command_channel=SATFAULT_STATUS"], ["channel"]),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, args, needles):
    from conftest import assert_one_line_error, satfault

    out = tmp_path / "out"
    result = satfault(*args, "--out", out)
    assert result.returncode == 2
    assert_one_line_error(result.stderr, *needles)
    assert not out.exists()


class FakeClock:
    """A clock that only sleeps move, each sleep waking ``overshoot`` late."""

    def __init__(self, overshoot: float = 0.0) -> None:
        self.now, self.overshoot, self.sleeps = 100.0, overshoot, []

    def __call__(self) -> float:
        self.now += 1e-7  # (reading the clock takes a little time: a spin ends)
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds > 0
        self.sleeps.append((self.now, seconds))
        self.now += seconds + self.overshoot


@pytest.mark.parametrize("overshoot", [0.0, 80e-6, 3e-3])
def test_the_pacer_sleeps_to_just_before_a_deadline_then_spins(overshoot):
    clock = FakeClock(overshoot)
    pacer = Pacer(clock, clock.sleep, spin_s=200e-6, poll_s=50e-6)
    deadline = clock.now + 1e-3
    assert pacer.wait_until(deadline) is False
    assert clock.now >= deadline
    # one sleep, ending SPIN_S before the deadline; the rest spun (or, woken past it, none)
    assert len(clock.sleeps) == 1
    start, nap = clock.sleeps[0]
    assert start + nap == pytest.approx(deadline - 200e-6, abs=1e-6)
    if overshoot < 200e-6:
        assert clock.now - deadline < 1e-6  # spun to the deadline, not slept past it
    # a deadline already past: no sleep
    clock.sleeps.clear()
    assert pacer.wait_until(clock.now - 1e-3) is False and not clock.sleeps


def test_the_pacer_polls_while_it_waits_and_stops_when_the_poll_says_so():
    clock = FakeClock()
    pacer = Pacer(clock, clock.sleep, spin_s=200e-6, poll_s=50e-6)
    calls: list[float] = []

    def poll() -> bool:
        calls.append(clock.now)
        return clock.now >= start + 420e-6  # (the period's command came)

    start = clock.now
    assert pacer.wait_until(start + 1e-3, poll) is True
    assert start + 420e-6 <= clock.now < start + 480e-6  # within a poll interval of it
    assert all(nap <= 50e-6 + 1e-12 for _, nap in clock.sleeps)
    assert np.diff(calls).max() <= 50e-6 + 1e-6
    # no command: the poll runs to the deadline, spinning its last SPIN_S
    calls.clear()
    start = clock.now

    def never() -> bool:
        calls.append(clock.now)
        return False

    assert pacer.wait_until(start + 1e-3, never) is False
    assert clock.now >= start + 1e-3 and calls[-1] > start + 1e-3 - 200e-6


def test_a_command_applies_at_its_arrival_within_the_period_being_integrated():
    clock0, t_k, t_next = 50.0, 0.004, 0.005
    # on time: the device time of its arrival
    assert application_time(clock0 + 0.0043, clock0, t_k, t_next) == pytest.approx(0.0043)
    # the arm already integrated past its arrival (the device was busy): from the arm's time
    assert application_time(clock0 + 0.0041, clock0, 0.0042, t_next) == 0.0042
    # arrived past the tick being integrated to (the device behind the wall clock): the tick
    assert application_time(clock0 + 0.0071, clock0, t_k, t_next) == t_next
    assert application_time(clock0 + 0.0071, clock0, t_next, t_next) == t_next


def test_the_docs_render_a_realtime_bench_report(tmp_path):
    """`satfault bench --realtime --out docs/bench/NAME.json` becomes the performance page's
    table (docs/_ext/bench_doc.py), a row the bench could not finish saying so."""
    import importlib.util
    import types

    path = Path(__file__).resolve().parents[1] / "docs" / "_ext" / "bench_doc.py"
    spec = importlib.util.spec_from_file_location("bench_doc", path)
    assert spec is not None and spec.loader is not None
    bench_doc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench_doc)
    dist = {"count": 100, "p50": 180.4, "p99": 263.2, "max": 400.0}
    row = {
        "backend": "compiled",
        "status": ["completed", "completed"],
        "device_on_time": 0.9951,
        "controller_on_time": 0.9912,
        "latency_us": dist,
        "compute_us": {**dist, "p50": 61.0, "p99": 97.0},
        "compute_cpu_us": {**dist, "p99": 88.0},
        "command_delay_us": {**dist, "p50": 301.0, "p99": 733.0},
        "round_trip_us": dist,
        "statuses_lost": 3,
        "stale_periods": 0,
        "tracking_ratio": 0.93,
        "machine_load": {"device": {"before": [0.42, 0.3, 0.2]}},
    }
    unfinished = {"backend": "symbolic", "status": "not finished within 420 s"}
    report = {
        "realtime": [row, unfinished],
        "machine": {"date": "D", "cpus": 2, "load_average": [0.42, 0.3, 0.2]},
        "command": "satfault bench --realtime --out docs/bench/realtime.json",
    }
    (tmp_path / "bench").mkdir()
    (tmp_path / "bench" / "realtime.json").write_text(json.dumps(report))
    bench_doc._generate(types.SimpleNamespace(srcdir=str(tmp_path)))
    page, figure = bench_doc.generated(
        tmp_path / "_generated", tmp_path / "bench" / "realtime.json"
    )
    text = page.read_text()
    assert "satfault bench --realtime --out docs/bench/realtime.json" in text
    assert "load average 0.42, 0.30, 0.20" in text
    cells = "0.995, 0.991 | 180 / 263 | 61 / 97 | 88 | 301 / 733 | 263 | 3, 0 | 0.93 | 0.4"
    assert f"| compiled | {cells} |" in text
    assert "| symbolic | not finished within 420 s |" in text
    # No row recorded histograms: no figure.
    assert not figure.exists()


def test_the_timing_histograms_count_every_status_and_the_docs_draw_them(tmp_path):
    """The real-time row's histograms (device/bench.py) hold every finite per-status time of
    the controller's timing.npz in bins of 10 µs-100 ms (one outside counted at the edge),
    and the performance page's figure is drawn from them."""
    import importlib.util
    import types

    import matplotlib.image

    from satfault_drake.device import bench as realtime

    arrival = np.cumsum(np.full(50, 1e-3))
    latency = np.linspace(50e-6, 900e-6, 50)
    latency[3] = np.nan  # a status with no command: not counted
    latency[4] = 2.0  # past the last edge: counted in the last bin
    compute = np.full(50, 120e-6)
    counts = realtime.timing_histograms(
        {"arrival": arrival, "latency": latency, "compute": compute}
    )
    edges = realtime.HISTOGRAM_EDGES_US
    assert sum(counts["latency"]) == 49 and counts["latency"][-1] >= 1
    assert sum(counts["compute"]) == 50 and sum(counts["loop_period"]) == 49
    k = int(np.searchsorted(edges, 120.0, side="right")) - 1
    assert counts["compute"][k] == 50  # all in the bin holding 120 µs
    path = Path(__file__).resolve().parents[1] / "docs" / "_ext" / "bench_doc.py"
    spec = importlib.util.spec_from_file_location("bench_doc", path)
    assert spec is not None and spec.loader is not None
    bench_doc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench_doc)
    row = {"backend": "compiled", "status": "completed", "histograms": counts,
           "histogram_edges_us": list(edges)}  # fmt: skip
    (tmp_path / "bench").mkdir()
    report = {"realtime": [row], "machine": {}, "command": "satfault bench --realtime"}
    (tmp_path / "bench" / "realtime.json").write_text(json.dumps(report))
    bench_doc._generate(types.SimpleNamespace(srcdir=str(tmp_path)))
    _, figure = bench_doc.generated(tmp_path / "_generated", tmp_path / "bench" / "realtime.json")
    pixels = matplotlib.image.imread(figure)
    assert pixels.shape[1] > 1000 and pixels[..., :3].std() > 0.05  # three drawn panels
