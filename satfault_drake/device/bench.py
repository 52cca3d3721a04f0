"""``satfault bench --realtime``: the two-process run of a 1 kHz scenario, in real time, one
row per controller backend (README, "The device over LCM"): the periods on time, the
end-to-end latency, the controller's compute per step and the tracking against the offline
run with the command one period late, with the machine's load."""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

REALTIME_SCENARIO = "fig3_proposed_sat_fault_1khz"
REALTIME_BACKENDS = ("compiled", "fused", "symbolic")
REALTIME_DURATION = 30.0
# The targets: periods on time (within 0.5 ms), latency p99 [µs], compute p99 [µs]
# (compiled backend), tracking ratio to the offline run.
REALTIME_TARGETS = {"on_time": 0.99, "latency_p99_us": 1000.0, "compute_p99_us": 300.0}


def _two_processes(
    folder: Path, backend: str, duration: float, port: int, limit: float
) -> tuple[dict[str, Any], dict[str, Any]] | None:
    url = f"udpm://239.255.76.67:{port}?ttl=0"
    common = ["--lcm", url, "--set", f"duration={duration}", "--quiet"]
    common += ["--set", "device.status_timeout_periods=1000"]
    base = [sys.executable, "-m", "satfault_drake"]
    device = subprocess.Popen(
        [*base, "device", REALTIME_SCENARIO, "--out", str(folder / "device"), *common],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    control = subprocess.Popen(
        [*base, "control", REALTIME_SCENARIO, "--out", str(folder / "control"), *common]
        + ["--set", f"backend={backend}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        for p in (control, device):
            p.communicate(timeout=limit)
    except subprocess.TimeoutExpired:  # a machine too loaded to finish: no row
        return None
    finally:
        for p in (control, device):
            if p.poll() is None:
                os.kill(p.pid, 9)
                p.communicate(timeout=10)
    read = [json.loads((folder / w / "summary.json").read_text()) for w in ("control", "device")]
    return read[0], read[1]


def realtime_rows(
    *,
    duration: float = REALTIME_DURATION,
    backends: tuple[str, ...] = REALTIME_BACKENDS,
    progress: Callable[[str], None] | None = None,
    keep: Path | None = None,
) -> list[dict[str, Any]]:
    """One real-time two-process run per backend; its row.

    Args:
        duration: Each run's simulated (and wall) duration [s].
        backends: The controller's backends.
        progress: Called with a line per run.
        keep: A folder to keep the runs' folders in (for the timing figure), if given.

    Returns:
        A row per backend: on-time fraction of the device's ticks and of the controller's
        loop, latency and compute p50/p99 [µs], the device's round trip, lost and stale
        counts, the tracking ratio, the machine's load.
    """
    from satfault_drake.scenario import load_scenario
    from satfault_drake.simulate import run_simulation
    from satfault_drake.systems.backends import BACKENDS

    late = load_scenario(
        REALTIME_SCENARIO, overrides={"duration": duration, "actuation.delay_periods": 1}
    )
    offline = run_simulation(late).summary["metrics"]["mean_e_tail"]
    rows = []
    for backend in backends:
        with tempfile.TemporaryDirectory(prefix="satfault-realtime-") as tmp:
            folder = Path(keep) / backend if keep else Path(tmp)
            folder.mkdir(parents=True, exist_ok=True)
            port = random.randint(7900, 7999)
            limit = 10 * duration + 120
            both = _two_processes(folder, backend, duration, port, limit)
        if both is None:
            rows.append({"scenario": REALTIME_SCENARIO, "backend": backend, "duration": duration,
                         "status": f"not finished within {limit:g} s"})  # fmt: skip
            continue
        ctl, dev = both
        t = ctl["timing"]
        tracking = ctl["metrics"].get("mean_e_tail")
        row = {
            "scenario": REALTIME_SCENARIO,
            "backend": backend,
            "duration": duration,
            "status": [ctl["status"], dev["status"]],
            "device_on_time": dev["timing"]["on_time_fraction"],
            "controller_on_time": t["on_time_fraction"],
            "latency_us": t["latency_us"],
            "compute_us": t["compute_us"],
            "loop_period_us": t["loop_period_us"],
            "round_trip_us": dev["timing"]["round_trip_us"],
            "deadline_misses": t["deadline_misses"],
            "statuses_lost": ctl["counts"]["statuses_lost"],
            "stale_periods": dev["counts"]["stale_periods"],
            "mean_e_tail": tracking,
            "offline_mean_e_tail": offline,
            "tracking_ratio": tracking / offline if tracking is not None else None,
            "machine_load": {"device": dev["machine_load"], "controller": ctl["machine_load"]},
        }
        row["meets"] = bool(
            (row["device_on_time"] or 0) >= REALTIME_TARGETS["on_time"]
            and (t["latency_us"]["p99"] or np.inf) <= REALTIME_TARGETS["latency_p99_us"]
            and (not BACKENDS[backend].compiles
                 or (t["compute_us"]["p99"] or np.inf) <= REALTIME_TARGETS["compute_p99_us"])
            and row["tracking_ratio"] is not None and row["tracking_ratio"] <= 2.0
        )  # fmt: skip
        rows.append(row)
        if progress:
            progress(
                f"realtime {backend}: on time {row['device_on_time']:.3f}, latency p99 "
                f"{t['latency_us']['p99']:.0f} us, compute p99 {t['compute_us']['p99']:.0f} us"
            )
    return rows


def format_realtime_table(rows: list[dict[str, Any]]) -> str:
    """The rows as a Markdown table."""
    head = (
        "| backend | on time (device, controller) | latency p50 / p99 [µs] | compute p50 / p99 "
        "[µs] | round trip p99 [µs] | lost, stale | ‖e‖ ratio | load (1 min) |\n"
        "|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for r in rows:
        if "latency_us" not in r:
            lines.append(f"| {r['backend']} | {r['status']} | | | | | | |")
            continue
        lat, comp = r["latency_us"], r["compute_us"]
        ratio = r["tracking_ratio"]
        lines.append(
            f"| {r['backend']} | {r['device_on_time']:.3f}, {r['controller_on_time']:.3f} | "
            f"{lat['p50']:.0f} / {lat['p99']:.0f} | {comp['p50']:.0f} / {comp['p99']:.0f} | "
            f"{r['round_trip_us']['p99']:.0f} | {r['statuses_lost']}, {r['stale_periods']} | "
            f"{ratio:.2f} | {r['machine_load']['device']['before'][0]:.1f} |"
            if ratio is not None
            else f"| {r['backend']} | {r['status']} | | | | | | |"
        )
    return "\n".join(lines)
