"""``satfault bench --realtime``: the two-process run of a 1 kHz scenario, in real time, one
row per controller backend (README, "The device over LCM"): the periods on time, the
end-to-end latency, the controller's compute per step (in wall and in CPU time) and the
tracking against the offline run with the command one period late, with the machine's load.

The real-time loop applies each command when it arrives, a fraction of a period after the
status it answers; the scenario's ``actuation`` delays by whole periods only (0 or 1), so the
comparison is the offline run with one period (the measured delay rounded up, when its p99 is
under a period, as the row's ``command_delay_us`` shows); the run with none is in the row
too."""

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
# The timing histograms' bins [µs]: log-spaced from 10 µs to 100 ms (a value outside is
# counted in the first or last bin), the same for every row so that rows compare.
HISTOGRAM_EDGES_US = np.geomspace(10.0, 1e5, 81)
# The controller's per-status arrays the histograms are of (timing.npz, seconds).
HISTOGRAMS = ("latency", "compute", "loop_period")


def timing_histograms(timing: dict[str, np.ndarray]) -> dict[str, list[int]]:
    """The counts of the controller's per-status times in :data:`HISTOGRAM_EDGES_US`' bins.

    Args:
        timing: The control run's ``timing.npz`` arrays (``latency``, ``compute`` and
            ``arrival``, in seconds).

    Returns:
        Per name of :data:`HISTOGRAMS`, the counts (a list of ints, one per bin); the loop
        period is the difference of consecutive arrivals.
    """
    values = {
        "latency": np.asarray(timing["latency"], dtype=float),
        "compute": np.asarray(timing["compute"], dtype=float),
        "loop_period": np.diff(np.asarray(timing["arrival"], dtype=float)),
    }
    edges = HISTOGRAM_EDGES_US
    out = {}
    for name in HISTOGRAMS:
        us = np.clip(values[name][np.isfinite(values[name])] * 1e6, edges[0], edges[-1])
        out[name] = [int(c) for c in np.histogram(us, bins=edges)[0]]
    return out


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

    def offline_run(delay_periods: int) -> float:
        overrides = {"duration": duration, "actuation.delay_periods": delay_periods}
        late = load_scenario(REALTIME_SCENARIO, overrides=overrides)
        return float(run_simulation(late).summary["metrics"]["mean_e_tail"])

    offline, offline_no_delay = offline_run(1), offline_run(0)
    rows = []
    for backend in backends:
        with tempfile.TemporaryDirectory(prefix="satfault-realtime-") as tmp:
            folder = Path(keep) / backend if keep else Path(tmp)
            folder.mkdir(parents=True, exist_ok=True)
            port = random.randint(7900, 7999)
            limit = 10 * duration + 120
            both = _two_processes(folder, backend, duration, port, limit)
            histograms = None
            if both is not None:
                with np.load(folder / "control" / "timing.npz") as timing:
                    histograms = timing_histograms(dict(timing))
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
            "compute_cpu_us": t.get("compute_cpu_us"),
            "device_tick_lateness_us": dev["timing"]["tick_lateness_us"],
            "device_loop_cpu_per_tick_us": dev["timing"].get("loop_cpu_per_tick_us"),
            "command_delay_us": dev["timing"].get("command_delay_us"),
            "loop_period_us": t["loop_period_us"],
            "round_trip_us": dev["timing"]["round_trip_us"],
            "deadline_misses": t["deadline_misses"],
            "statuses_lost": ctl["counts"]["statuses_lost"],
            "stale_periods": dev["counts"]["stale_periods"],
            "statuses_skipped_late": dev["counts"].get("statuses_skipped_late"),
            "mean_e_tail": tracking,
            "offline_mean_e_tail": offline,
            "offline_mean_e_tail_no_delay": offline_no_delay,
            "tracking_ratio": tracking / offline if tracking is not None else None,
            "machine_load": {"device": dev["machine_load"], "controller": ctl["machine_load"]},
            "histograms": histograms,
            "histogram_edges_us": [float(x) for x in HISTOGRAM_EDGES_US],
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


def _us(d: dict[str, Any] | None, key: str) -> str:
    value = (d or {}).get(key)
    return "–" if value is None else f"{value:.0f}"


def format_realtime_table(rows: list[dict[str, Any]]) -> str:
    """The rows as a Markdown table (a statistic a row's run did not record: –)."""
    head = (
        "| backend | on time (device, controller) | latency p50 / p99 [µs] | compute p50 / p99 "
        "[µs] | compute CPU p99 [µs] | command delay p50 / p99 [µs] | round trip p99 [µs] | "
        "lost, stale | ‖e‖ ratio | load (1 min) |\n"
        "|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for r in rows:
        ratio = r.get("tracking_ratio")
        if "latency_us" not in r or ratio is None:
            lines.append(f"| {r['backend']} | {r['status']} |" + " |" * 8)
            continue
        lat, comp, delay = r["latency_us"], r["compute_us"], r.get("command_delay_us")
        lines.append(
            f"| {r['backend']} | {r['device_on_time']:.3f}, {r['controller_on_time']:.3f} | "
            f"{_us(lat, 'p50')} / {_us(lat, 'p99')} | {_us(comp, 'p50')} / {_us(comp, 'p99')} | "
            f"{_us(r.get('compute_cpu_us'), 'p99')} | {_us(delay, 'p50')} / {_us(delay, 'p99')} | "
            f"{_us(r['round_trip_us'], 'p99')} | {r['statuses_lost']}, {r['stale_periods']} | "
            f"{ratio:.2f} | {r['machine_load']['device']['before'][0]:.1f} |"
        )
    return "\n".join(lines)
