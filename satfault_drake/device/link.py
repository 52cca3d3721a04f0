"""What the device and the controller processes share: the scenario's checks for a
two-process run, the LCM bus (Drake's LcmBuses config), the timing statistics and the run
folder's writing."""

from __future__ import annotations

import dataclasses as dc
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.lcm import DrakeLcm, DrakeLcmParams
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmInterfaceSystem

from satfault_drake.files import atomic_folder, one_line
from satfault_drake.scenario import DeviceConfig, Scenario, ScenarioError, dump_scenario

# Within this much of its schedule a period is on time [s] (the bench's measure).
ON_TIME_S = 0.5e-3


def device_config(scenario: Scenario) -> DeviceConfig:
    """The scenario's ``device`` section, or its defaults."""
    return scenario.device if scenario.device is not None else DeviceConfig()


def check_two_process(scenario: Scenario, lockstep: bool) -> DeviceConfig:
    """Refuses a scenario the two processes cannot run; returns its device section.

    Args:
        scenario: The scenario, checked already (:meth:`Scenario.check`).
        lockstep: Whether the run is the deterministic lockstep one.

    Returns:
        The device section (its defaults when the scenario has none).

    Raises:
        ScenarioError: A continuous time model (the controller is sampled at the servo
            period), an ``actuation`` section (the command's delay is the processes' own),
            or fault injection with ``lockstep``.
    """
    if scenario.time_model.kind != "sampled":
        raise ScenarioError(
            "time_model.kind: the two-process run needs `sampled` (time_model.period is the "
            f"servo period), got {scenario.time_model.kind!r}"
        )
    if scenario.actuation is not None:
        raise ScenarioError(
            "actuation: not allowed in a two-process run (the command's delay is the "
            "processes' own); remove the section"
        )
    config = device_config(scenario)
    faults = config.faults
    if lockstep and (faults.drop_fraction > 0 or faults.delay > 0 or faults.jitter > 0):
        raise ScenarioError(
            "device.faults: fault injection is not allowed with --lockstep (a lockstep run "
            "is the deterministic one); set them to 0 or run in real time"
        )
    return config


def add_lcm(config: DeviceConfig, builder: DiagramBuilder, url: str | None) -> DrakeLcm:
    """The bus of the device section (Drake's LcmBuses config), pumped by the diagram.

    As ApplyLcmBusConfig does, the bus's DrakeLcm goes into ``builder`` in an
    LcmInterfaceSystem (the simulator handles its messages at each step); it is made here
    from the bus's DrakeLcmParams because the interface ApplyLcmBusConfig returns has no
    Subscribe or Publish in Python.

    Args:
        config: The device section.
        builder: The process's diagram builder.
        url: ``--lcm URL``: replaces the bus's lcm_url when given.

    Returns:
        The bus's LCM interface.
    """
    params = config.lcm_buses[config.bus]
    lcm = DrakeLcm(
        DrakeLcmParams(
            lcm_url=url or params.lcm_url,
            channel_suffix=params.channel_suffix,
            defer_initialization=params.defer_initialization,
        )
    )
    system = builder.AddSystem(LcmInterfaceSystem(lcm))
    system.set_name(f"lcm_{config.bus}")
    return lcm


def distribution(values: Sequence[float] | np.ndarray, scale: float = 1e6) -> dict[str, Any]:
    """p50, p99 and max of ``values`` (scaled: µs from s by default), and their count.

    Args:
        values: The samples [s].
        scale: Multiplies each statistic (1e6: µs).

    Returns:
        ``{"count", "p50", "p99", "max"}``, None for each statistic of no sample.
    """
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"count": 0, "p50": None, "p99": None, "max": None}
    return {
        "count": int(a.size),
        "p50": float(np.percentile(a, 50) * scale),
        "p99": float(np.percentile(a, 99) * scale),
        "max": float(a.max() * scale),
    }


def machine_load() -> list[float]:
    """The machine's 1-, 5- and 15-minute load averages (the real-time figures' context)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


@dc.dataclass
class Folder:
    """A two-process run's folder: its arrays files, summary and scenario."""

    arrays: dict[str, dict[str, np.ndarray]]  # file name -> arrays
    summary: dict[str, Any]
    scenario: Scenario

    def write(self, out_dir: Path) -> Path:
        """Writes the folder atomically (files.atomic_folder): all of it, or nothing.

        Args:
            out_dir: The folder, checked before the run (files.check_output_folder).

        Returns:
            ``out_dir``.
        """
        from satfault_drake.simulate import _json_safe

        with atomic_folder(out_dir) as tmp:
            for name, arrays in self.arrays.items():
                np.savez(tmp / name, **arrays)  # type: ignore[arg-type]
            text = json.dumps(_json_safe(self.summary), indent=2, allow_nan=False)
            (tmp / "summary.json").write_text(text + "\n")
            (tmp / "scenario.yaml").write_text(dump_scenario(self.scenario))
        return out_dir


def describe(error: BaseException) -> str:
    """An exception as one line, for a summary's reason."""
    return one_line(f"{type(error).__name__}: {error}", 300)
