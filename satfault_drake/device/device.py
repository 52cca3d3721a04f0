"""The device process (``satfault device``): the scenario's arm, standing in for the real one.

It holds the device half of the scenario's diagram (``build_diagram(..., half="device")``:
the MultibodyPlant, the actuator's saturation and loss of effectiveness (3)-(4), the device's
``sensing`` and ``friction``), advanced by Drake's Simulator in real time. The loop keeps its
own wall-clock schedule (pacing.py; the Simulator's own pacing returns from ``AdvanceTo`` as
soon as the step's start is due, a period early): at each servo tick t_k = k T (wall time
clock0 + t_k, slept to and spun the last ``SPIN_S``) it publishes the status (messages.py);
then, polling the bus without blocking, it applies each command when it arrives: the arm is
integrated to the command's arrival under the torque held until then, and the new command
holds from there (pacing.application_time). Once the command answering the status of t_k
has come, or ``GUARD_S`` before t_{k+1}, the arm is integrated to t_{k+1}; a command arriving
later applies from t_{k+1}. A tick more than a period late (a paused or starved process)
sends no status and waits for nothing: the arm is integrated tick by tick, each logged, until
the loop is back on the wall clock. Each command's application time is in ``messages.npz``. The
real-time loop is therefore the sampled-data one with the command late by the round trip,
between the offline scenario with ``actuation.delay_periods: 0`` and ``1`` when the round
trip is under a period. In ``--lockstep`` the simulator runs as fast as it can: the device
publishes the status of t_k, waits for the command computed from it, and applies that command
over [t_k, t_{k+1}) — the zero-order hold of the sampled-data simulation.

Its safety is the real drivers': a command computed from a status more than
``device.command_timeout_periods`` periods old means zero torque (each such stop counted,
with when it happened); a command over ū is saturated by the actuator (counted); a non-finite
command means zero torque (logged); a malformed command, one with the wrong joint count or
not in torque mode is refused (counted) and the last good one stays. ``device.faults`` drops
messages both ways and delays the commands.

The run folder: ``log.npz`` (per tick: t, the true q and v, the command held, the applied
torque, the command's age, the mode), ``messages.npz`` (each command's arrival: wall time,
device time, utime, outcome, the device time it applied from (NaN: never, a newer one came
first or it was refused); each status's send time), ``summary.json`` and ``scenario.yaml``.
"""

from __future__ import annotations

import dataclasses as dc
import gc
import math
import time
from typing import Any

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder

from satfault_drake.device.link import (
    ON_TIME_S,
    Folder,
    add_lcm,
    check_two_process,
    distribution,
    machine_load,
)
from satfault_drake.device.messages import (
    MODE_IDLE,
    MODE_MOVE,
    MODE_STOPPED,
    REFUSALS,
    Command,
    read_command,
    status_message,
    utime_of,
)
from satfault_drake.device.pacing import GUARD_S, Pacer, application_time
from satfault_drake.diagram import build_diagram
from satfault_drake.scenario import Scenario

DEVICE_FILES = ("log.npz", "messages.npz", "summary.json", "scenario.yaml")
# A command's outcome in messages.npz.
OUTCOMES = ("accepted", "dropped", *REFUSALS, "out_of_order")
# The window of control_command_success_rate [periods].
SUCCESS_WINDOW = 100
# The handshake's status, and a lockstep status whose command has not come, are sent again
# after this long [s] (the bus keeps one message a channel between two handlings: a
# repeated message may push out the next).
RESEND_S = 0.02
# The real-time run's last status is sent this many times more, a period apart.
END_REPEATS = 10


@dc.dataclass
class _Arrival:
    wall: float  # perf_counter at arrival
    data: bytes
    release: float  # perf_counter from which the device may use it (injected delay)


@dc.dataclass
class DeviceResult:
    """What the device run produced."""

    folder: Folder
    status: str


class _Inbox:
    """The command channel's subscriber: each message's arrival, the injected faults."""

    def __init__(self, config: Any, rng: np.random.Generator) -> None:
        self.faults = config.faults
        self.rng = rng
        self.pending: list[_Arrival] = []
        self.dropped = 0

    def handle(self, data: bytes) -> None:
        now = time.perf_counter()
        f = self.faults
        if f.drop_fraction > 0 and self.rng.random() < f.drop_fraction:
            self.dropped += 1
            self.pending.append(_Arrival(now, b"", math.inf))  # recorded, never used
            return
        extra = f.delay + (self.rng.uniform(0.0, f.jitter) if f.jitter > 0 else 0.0)
        self.pending.append(_Arrival(now, bytes(data), now + extra))


def run_device(
    scenario: Scenario,
    *,
    lockstep: bool = False,
    lcm_url: str | None = None,
) -> DeviceResult:
    """Runs the device for the scenario's duration (or until stopped); writes nothing.

    Args:
        scenario: The scenario (checked): its arm, actuator, device effects and ``device``.
        lockstep: Wait for each status's command and apply it over that period.
        lcm_url: Replaces the bus's lcm_url.

    Returns:
        The run's folder contents and its status: ``completed``, ``no_controller`` (no first
        command within device.start_timeout), ``lost_controller`` (lockstep: no command
        within device.lockstep_timeout) or ``interrupted`` (SIGINT, SIGTERM).

    Raises:
        ScenarioError: A scenario two processes cannot run (link.check_two_process).
    """
    config = check_two_process(scenario, lockstep)
    built = build_diagram(scenario, half="device")
    n, T = built.robot.n, scenario.time_model.period
    builder = DiagramBuilder()
    half = builder.AddSystem(built.diagram)
    half.set_name("device")
    lcm = add_lcm(config, builder, lcm_url)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    simulator.set_target_realtime_rate(0.0)  # (real time: the loop's own schedule)
    root = simulator.get_mutable_context()
    context = half.GetMyMutableContextFromRoot(root)
    plant_context = built.plant.GetMyMutableContextFromRoot(root)
    built.plant.SetPositions(plant_context, np.asarray(scenario.initial.q, dtype=float))
    built.plant.SetVelocities(plant_context, np.asarray(scenario.initial.v, dtype=float))
    tau_port = half.GetInputPort("tau_cmd")
    tau_port.FixValue(context, np.zeros(n))
    state_port = half.GetOutputPort("state")
    measured_port = half.GetOutputPort("measured_state")
    applied_port = half.GetOutputPort("tau_applied")
    u_max = np.asarray(scenario.actuator.u_max, dtype=float)

    rng = np.random.default_rng(config.faults.seed)
    inbox = _Inbox(config, rng)
    lcm.Subscribe(config.command_channel, inbox.handle)
    steps = int(round(scenario.duration / T))
    # per tick
    rows: dict[str, list[Any]] = {k: [] for k in ("t", "state", "tau_cmd", "tau_applied")}
    ages, modes, late, sent_wall = [], [], [], []
    # per command arrival
    arrivals: dict[str, list[Any]] = {k: [] for k in ("wall", "t", "utime", "outcome", "applied_t")}
    counts = {k: 0 for k in ("statuses_sent", "statuses_dropped", "commands_over_u_max")}
    # the drops of the run's statuses, not of the handshake's or the end's repeats
    counts["statuses_dropped_running"] = 0
    counts["statuses_resent"] = 0  # --lockstep: a status sent again, its command not come
    counts["statuses_skipped_late"] = 0  # real time: a tick a period late, its status not sent
    refused = {k: 0 for k in REFUSALS}
    out_of_order = 0
    stale_events: list[dict[str, Any]] = []
    non_finite_events: list[dict[str, Any]] = []
    round_trips: list[float] = []
    status_wall: dict[int, float] = {}  # utime -> perf_counter at its send
    fresh = np.zeros(SUCCESS_WINDOW, dtype=bool)
    current: Command | None = None  # the last good command received
    unapplied: int | None = None  # its index in arrivals, until it applies
    unapplied_nan: dict[str, Any] | None = None  # its event, if it is non-finite
    held = np.zeros(n)
    tau_applied_last = np.zeros(n)
    stale = False
    status, reason = "completed", ""
    wall0 = time.perf_counter()
    load_before = machine_load()
    pacer = Pacer()

    def sim_time_of(wall: float) -> float:
        return wall - clock0 if not lockstep else root.get_time()

    def take(now: float) -> float | None:
        """Moves the commands released by ``now`` from the inbox; the release time of the
        newest one that became current (None: none did)."""
        nonlocal current, out_of_order, unapplied, unapplied_nan
        newer: float | None = None
        keep = []
        for a in inbox.pending:
            if a.release > now and a.data:
                keep.append(a)
                continue
            arrivals["wall"].append(a.wall - wall0)
            arrivals["t"].append(sim_time_of(a.wall) if started else 0.0)
            arrivals["applied_t"].append(math.nan)
            if not a.data:
                arrivals["utime"].append(-1)
                arrivals["outcome"].append(OUTCOMES.index("dropped"))
                continue
            got = read_command(a.data, n)
            if isinstance(got, str):
                refused[got] += 1
                arrivals["utime"].append(-1)
                arrivals["outcome"].append(OUTCOMES.index(got))
                continue
            arrivals["utime"].append(got.utime)
            if got.utime in status_wall:
                round_trips.append(a.wall - status_wall[got.utime])
            if current is not None and got.utime < current.utime:
                out_of_order += 1
                arrivals["outcome"].append(OUTCOMES.index("out_of_order"))
                continue
            if got.tau is None:
                refused["non_finite"] += 1
                # ("t": from when it applies, set by apply)
                non_finite_events.append({"t": root.get_time(), "utime": got.utime})
                arrivals["outcome"].append(OUTCOMES.index("non_finite"))
            else:
                arrivals["outcome"].append(OUTCOMES.index("accepted"))
                if (np.abs(got.tau) > u_max).any():
                    counts["commands_over_u_max"] += 1
            current, newer = got, a.release
            unapplied = len(arrivals["wall"]) - 1
            unapplied_nan = non_finite_events[-1] if got.tau is None else None
        inbox.pending = keep
        return newer

    def apply(t: float) -> int:
        """Chooses the torque to hold from ``t`` on; returns the mode."""
        nonlocal held, stale, unapplied, unapplied_nan
        if unapplied is not None:
            arrivals["applied_t"][unapplied] = t
            unapplied = None
        if unapplied_nan is not None:
            unapplied_nan["t"] = t
            unapplied_nan = None
        if current is None:
            held = np.zeros(n)
            return MODE_IDLE
        age = t - current.utime * 1e-6
        if age > (config.command_timeout_periods + 0.5) * T:
            if not stale:
                stale_events.append(
                    {
                        "t": t,
                        "last_command_t": current.utime * 1e-6,
                        "periods_since_last_command": age / T,
                    }
                )
            stale, held = True, np.zeros(n)
            return MODE_STOPPED
        stale = False
        held = np.zeros(n) if current.tau is None else current.tau
        return MODE_MOVE

    def publish(k: int) -> None:
        utime = utime_of(k * T)
        if config.faults.drop_fraction > 0 and rng.random() < config.faults.drop_fraction:
            counts["statuses_dropped"] += 1
            counts["statuses_dropped_running"] += started and not ending
            return
        data = status_message(
            utime,
            measured_port.Eval(context),
            tau_applied_last,
            held,
            float(fresh.mean()),
            modes[-1] if modes else MODE_IDLE,
            time.time(),
        )
        status_wall[utime] = time.perf_counter()
        sent_wall.append(status_wall[utime] - wall0)
        lcm.Publish(config.status_channel, data)
        counts["statuses_sent"] += 1

    started = ending = False
    clock0 = wall0
    gc.disable()  # (a collection would pause the loop for milliseconds as its lists grow)
    cpu0 = time.process_time()
    try:
        # The handshake: the status of t_0 until a first command answers it.
        deadline = time.perf_counter() + config.start_timeout
        while not started:
            publish(0)
            lcm.HandleSubscriptions(int(RESEND_S * 1e3))
            take(time.perf_counter())
            if current is not None:
                started = True
            elif time.perf_counter() > deadline:
                status = "no_controller"
                reason = f"no command within device.start_timeout = {config.start_timeout:g} s"
                break
        if started:
            simulator.Initialize()
            clock0 = time.perf_counter()
        k, want, t_next, behind = 0, 0, 0.0, False

        def poll() -> bool:
            """The window's poll: applies each command as it comes; True once the status of
            t_k is answered."""
            nonlocal tau_applied_last
            lcm.HandleSubscriptions(0)
            release = take(time.perf_counter())
            if release is not None:
                s = application_time(release, clock0, root.get_time(), t_next)
                if s > root.get_time() + 1e-9:
                    simulator.AdvanceTo(s)  # under the torque held until the command came
                apply(s)
                tau_port.FixValue(context, held)
                tau_applied_last = applied_port.Eval(context).copy()
            return current is not None and current.utime >= want

        while started:
            t_k = k * T
            if k > 0 and not lockstep:
                pacer.wait_until(clock0 + t_k)
                now = time.perf_counter()
                late.append((now - clock0) - t_k)
                behind = now - clock0 >= t_k + T
                if behind:  # a period late: this tick's status is not sent (the arm goes on)
                    counts["statuses_skipped_late"] += 1
                else:
                    publish(k)
                take(now)
            mode = apply(t_k)
            modes.append(mode)
            tau_port.FixValue(context, held)
            fresh[k % SUCCESS_WINDOW] = mode == MODE_MOVE
            x = state_port.Eval(context)
            applied = applied_port.Eval(context)
            rows["t"].append(t_k)
            rows["state"].append(x.copy())
            rows["tau_cmd"].append(held.copy())
            rows["tau_applied"].append(applied.copy())
            ages.append(t_k - current.utime * 1e-6 if current is not None else math.inf)
            tau_applied_last = applied.copy()
            if k >= steps:
                break
            t_next = (k + 1) * T
            if not lockstep and not behind:  # the window: each command applied as it comes
                want = utime_of(t_k)
                pacer.wait_until(clock0 + t_next - GUARD_S, poll)
            simulator.AdvanceTo(t_next)
            k += 1
            if lockstep and k <= steps:  # publish t_{k}, wait for its command
                publish(k)
                deadline = time.perf_counter() + config.lockstep_timeout
                resend = time.perf_counter() + RESEND_S
                want = utime_of(k * T)
                while current is None or current.utime < want:
                    lcm.HandleSubscriptions(1)
                    take(time.perf_counter())
                    if time.perf_counter() > resend:  # a message lost on the bus: again
                        publish(k)
                        counts["statuses_resent"] += 1
                        resend += RESEND_S
                    if time.perf_counter() > deadline:
                        status = "lost_controller"
                        reason = (
                            f"no command for the status of t = {k * T:g} s within "
                            f"device.lockstep_timeout = {config.lockstep_timeout:g} s"
                        )
                        break
                if status != "completed":
                    break
        if status == "completed" and started and not lockstep:  # the last status, repeated
            # (the controller stops on it; the bus may drop one)
            ending = True
            for _ in range(END_REPEATS):
                lcm.HandleSubscriptions(max(1, int(T * 1e3)))
                take(time.perf_counter())
                publish(steps)
    except KeyboardInterrupt:
        status, reason = "interrupted", "interrupted by a signal"
    finally:
        gc.enable()
    loop_cpu_s = time.process_time() - cpu0
    wall_s = time.perf_counter() - wall0
    t_end = rows["t"][-1] if rows["t"] else 0.0
    state = np.array(rows["state"]).reshape(-1, 2 * n)
    log = {
        "t": np.array(rows["t"]),
        "q": state[:, :n],
        "v": state[:, n:],
        "tau_cmd": np.array(rows["tau_cmd"]).reshape(-1, n),
        "tau_applied": np.array(rows["tau_applied"]).reshape(-1, n),
        "command_age": np.array(ages, dtype=float),
        "mode": np.array(modes, dtype=np.int64),
    }
    messages = {
        "command_wall": np.array(arrivals["wall"], dtype=float),
        "command_t": np.array(arrivals["t"], dtype=float),
        "command_utime": np.array(arrivals["utime"], dtype=np.int64),
        "command_outcome": np.array(arrivals["outcome"], dtype=np.int64),
        "command_applied_t": np.array(arrivals["applied_t"], dtype=float),
        "outcomes": np.array(OUTCOMES),
        "status_wall": np.array(sent_wall, dtype=float),
    }
    lateness = np.array(late, dtype=float)
    applied_delay = messages["command_applied_t"] - messages["command_utime"] * 1e-6
    applied_delay = applied_delay[messages["command_utime"] >= 0]
    zero_after = [
        float(np.abs(log["tau_applied"][log["t"] >= e["t"] - 1e-12][:1]).max(initial=0.0))
        for e in stale_events
    ]
    summary = {
        "scenario": scenario.name,
        "role": "device",
        "status": status,
        "reason": reason,
        "lockstep": lockstep,
        "lcm_url": lcm.get_lcm_url(),
        "period": T,
        "duration": scenario.duration,
        "t_end": t_end,
        "wall_s": wall_s,
        "machine_load": {"before": load_before, "after": machine_load()},
        "counts": {
            **counts,
            "commands_received": len(arrivals["wall"]),
            "commands_accepted": arrivals["outcome"].count(0),
            "commands_dropped": inbox.dropped,
            "commands_delayed": (
                len(arrivals["wall"]) - inbox.dropped
                if config.faults.delay > 0 or config.faults.jitter > 0
                else 0
            ),
            "commands_refused": dict(refused),
            "commands_out_of_order": out_of_order,
            "stale_periods": int(np.sum(log["mode"] == MODE_STOPPED)),
        },
        "stale_events": stale_events,
        "stale_zero_torque": zero_after,
        "non_finite_commands": non_finite_events,
        "timing": {
            "tick_lateness_us": distribution(lateness),
            "on_time_fraction": (
                float(np.mean(np.abs(lateness) <= ON_TIME_S)) if lateness.size else None
            ),
            "round_trip_us": distribution(round_trips),
            # each applied command's device time from its status's t_k to when it applied
            # (the actuation delay the loop had; lockstep: 0)
            "command_delay_us": distribution(applied_delay),
            # the loop's CPU time per tick (the handshake's included)
            "loop_cpu_per_tick_us": loop_cpu_s / len(rows["t"]) * 1e6 if rows["t"] else None,
        },
        "faults": dc.asdict(config.faults),
    }
    return DeviceResult(
        Folder({"log.npz": log, "messages.npz": messages}, summary, scenario), status
    )
