"""The controller process (``satfault control``): the law's half of the scenario's diagram.

It holds the controller half (``build_diagram(..., half="controller")``: the same blocks and
wiring as the simulated closed loop, on the scenario's backend, sampled at the servo period,
with the Lyapunov monitor and the loggers), driven by the device's statuses: for the status of
t_k it advances its diagram to t_k (the sample updates of the earlier periods, with the
statuses they saw), fixes the status's (q̃, v̂) and τ_applied on its inputs, evaluates τᵖ and
publishes the command with the status's utime. A lost status leaves the last one held, as the
zero-order hold of the sampled-data loop does.

It stops ``completed`` at the status of t = duration, ``lost_device`` when no new status came
for ``device.status_timeout_periods`` periods (in --lockstep, device.lockstep_timeout; before
the first, device.start_timeout), ``interrupted`` on SIGINT or SIGTERM: each stop but
``completed`` first sends a zero-torque command. The run folder is ``satfault run``'s
(``log.npz``, ``summary.json`` with the tracking metrics, ``scenario.yaml``), the summary adding
``timing`` and ``counts``, and ``timing.npz`` (per status: arrival, compute time, in wall and
in CPU time, end-to-end latency).
"""

from __future__ import annotations

import gc
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from satfault_drake.device.link import (
    ON_TIME_S,
    Folder,
    add_lcm,
    check_two_process,
    describe,
    distribution,
    machine_load,
)
from satfault_drake.device.messages import REFUSALS, Status, command_message, read_status
from satfault_drake.diagram import build_diagram
from satfault_drake.scenario import Scenario
from satfault_drake.simulate import collect_log, metrics

CONTROL_FILES = ("log.npz", "timing.npz", "summary.json", "scenario.yaml")


def run_control(
    scenario: Scenario,
    *,
    lockstep: bool = False,
    lcm_url: str | None = None,
) -> tuple[Folder, str]:
    """Runs the controller until the device's run ends (or it is lost); writes nothing.

    Args:
        scenario: The scenario (checked).
        lockstep: Wait for each status as long as device.lockstep_timeout.
        lcm_url: Replaces the bus's lcm_url.

    Returns:
        The run folder's contents, and the status: ``completed``, ``lost_device``,
        ``interrupted`` or ``failed``.

    Raises:
        ScenarioError: A scenario two processes cannot run (link.check_two_process).
    """
    config = check_two_process(scenario, lockstep)
    built = build_diagram(scenario, half="controller")
    n, T = built.robot.n, scenario.time_model.period
    builder = DiagramBuilder()
    half = builder.AddSystem(built.diagram)
    half.set_name("controller")
    lcm = add_lcm(config, builder, lcm_url)
    diagram = builder.Build()
    simulator = Simulator(diagram)  # (driven by the statuses' times, not paced)
    root = simulator.get_mutable_context()
    context = half.GetMyMutableContextFromRoot(root)
    state_port, applied_port = half.GetInputPort("state"), half.GetInputPort("tau_applied")
    q0 = np.asarray(scenario.initial.q, dtype=float)
    state_port.FixValue(context, np.concatenate([q0, np.asarray(scenario.initial.v, float)]))
    applied_port.FixValue(context, np.zeros(n))
    tau_port = half.GetOutputPort("tau_cmd")
    loggers = [(lg, lg.GetMyContextFromRoot(root)) for lg in built.loggers.values()]
    log_every = max(1, int(round(scenario.log_period / T)))
    period_us = T * 1e6
    last_k = int(round(scenario.duration / T))

    inbox: list[tuple[float, float, bytes]] = []  # (arrival, its thread CPU time, data)

    def receive(data: bytes) -> None:
        inbox.append((time.perf_counter(), time.thread_time(), data))

    lcm.Subscribe(config.status_channel, receive)
    refused = {k: 0 for k in REFUSALS}
    counts = {"statuses_received": 0, "statuses_lost": 0, "statuses_skipped": 0}
    counts |= {"statuses_repeated": 0, "commands_sent": 0}
    rows: dict[str, list[float]] = {
        k: [] for k in ("utime", "arrival", "compute", "compute_cpu", "latency")
    }
    status, reason = "completed", ""
    last: Status | None = None
    last_arrival = time.perf_counter()
    wall0 = last_arrival
    load_before = machine_load()
    logged_k = -1
    seen_k: int | None = None  # the newest status's period seen

    def send(utime: int, tau: np.ndarray) -> None:
        lcm.Publish(config.command_channel, command_message(utime, tau))
        counts["commands_sent"] += 1

    simulator.Initialize()
    gc.disable()  # (a collection would pause the loop for milliseconds as its lists grow)
    cpu0 = time.process_time()
    try:
        while True:
            if last is None:
                timeout = config.start_timeout
            elif lockstep:
                timeout = config.lockstep_timeout
            else:
                timeout = config.status_timeout_periods * T
            while not inbox and time.perf_counter() - last_arrival < timeout:
                lcm.HandleSubscriptions(1)  # (returns once a message is handled)
            if not inbox:
                status = "lost_device"
                what = "first status" if last is None else "new status"
                reason = f"no {what} within {timeout:g} s"
                break
            # the newest good status; the ones before it are late
            batch, inbox[:] = list(inbox), []
            chosen: tuple[float, float, Status] | None = None
            for arrival, cpu, data in batch:
                got = read_status(data, n)
                if isinstance(got, str):
                    refused[got] += 1
                    continue
                counts["statuses_received"] += 1
                k = int(round(got.utime / period_us))
                if seen_k is not None and k > seen_k:  # the periods between: lost
                    counts["statuses_lost"] += k - seen_k - 1
                seen_k = k if seen_k is None else max(seen_k, k)
                if chosen is not None:
                    counts["statuses_skipped"] += 1
                chosen = (arrival, cpu, got)
            if chosen is None:
                continue
            arrival, cpu, got = chosen
            if last is not None and got.utime < last.utime:
                counts["statuses_skipped"] += 1
                continue
            k = int(round(got.utime / period_us))
            if last is not None and got.utime == last.utime:
                counts["statuses_repeated"] += 1  # (the device's handshake) answered again
            else:
                if k * T > root.get_time():  # the sample updates before t_k, on the inputs
                    simulator.AdvanceTo(k * T)  # they held (AdvanceTo(t) would update at t)
            state_port.FixValue(context, got.state)
            applied_port.FixValue(context, got.tau_applied)
            tau = tau_port.Eval(context)
            send(got.utime, tau)
            sent, cpu_sent = time.perf_counter(), time.thread_time()
            wall_sent = time.time()
            rows["utime"].append(got.utime)
            rows["arrival"].append(arrival - wall0)
            rows["compute"].append(sent - arrival)
            rows["compute_cpu"].append(cpu_sent - cpu)
            rows["latency"].append(wall_sent - got.robot_utime * 1e-6)
            last, last_arrival = got, arrival
            if k % log_every == 0 and k != logged_k:
                for logger, logger_context in loggers:
                    logger.ForcedPublish(logger_context)
                logged_k = k
            if k >= last_k:
                break
    except KeyboardInterrupt:
        status, reason = "interrupted", "interrupted by a signal"
    except Exception as e:  # a block's (a singular matrix, say): stop safely, keep the log
        status, reason = "failed", describe(e)
    finally:
        gc.enable()
    loop_cpu_s = time.process_time() - cpu0
    if status != "completed":  # zero torque, answering the last status
        send(last.utime if last is not None else 0, np.zeros(n))
    wall_s = time.perf_counter() - wall0
    log = collect_log(built, root)
    utime = np.array(rows["utime"], dtype=np.int64)
    arrival = np.array(rows["arrival"])
    loop_period = np.diff(arrival) if arrival.size > 1 else np.zeros(0)
    steps = np.diff(utime) / period_us if utime.size > 1 else np.zeros(0)
    # a period's schedule: a status every T (a lost one: the periods it spans)
    off = loop_period - steps * T
    timing = {
        "loop_period_us": distribution(loop_period),
        "on_time_fraction": float(np.mean(np.abs(off) <= ON_TIME_S)) if off.size else None,
        "compute_us": distribution(rows["compute"]),
        # the same span in the thread's CPU time: the step's own cost, without the time
        # the operating system gave to other processes
        "compute_cpu_us": distribution(rows["compute_cpu"]),
        # the loop's CPU time per status answered
        "loop_cpu_per_step_us": loop_cpu_s / len(rows["utime"]) * 1e6 if rows["utime"] else None,
        "latency_us": distribution(rows["latency"]),
        "deadline_misses": int(np.sum(np.array(rows["latency"]) > T)),
    }
    t_end = float(utime[-1] * 1e-6) if utime.size else 0.0
    summary = {
        "scenario": scenario.name,
        "role": "controller",
        "law": scenario.controller.law,
        "backend": scenario.backend,
        "time_model": scenario.time_model.kind,
        "status": status,
        "reason": reason,
        "lockstep": lockstep,
        "lcm_url": lcm.get_lcm_url(),
        "period": T,
        "t_end": t_end,
        "duration": scenario.duration,
        "wall_s": wall_s,
        "build_s": built.build_s,
        "machine_load": {"before": load_before, "after": machine_load()},
        "counts": {**counts, "statuses_refused": refused},
        "timing": timing,
        "metrics": metrics(log, scenario.duration, scenario.actuator.u_max)
        if log["t"].size
        else {},
    }
    arrays = {
        "utime": utime,
        "arrival": arrival,
        "compute": np.array(rows["compute"]),
        "compute_cpu": np.array(rows["compute_cpu"]),
        "latency": np.array(rows["latency"]),
    }
    return Folder({"log.npz": log, "timing.npz": arrays}, summary, scenario), status
