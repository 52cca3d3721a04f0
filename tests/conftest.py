"""Shared fixtures: the scenario files, the robot model, and cached paper runs."""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from satfault_drake.robot import RobotModel
from satfault_drake.scenario import RobotConfig, load_scenario

ROOT = Path(__file__).resolve().parents[1]
DIAGRAMS = ROOT / "diagrams"


def scenario_path(name: str) -> Path:
    return DIAGRAMS / f"{name}.yaml"


@functools.cache
def paper_run(name: str):
    """The Drake run of a paper scenario, computed once per test session."""
    from satfault_drake.simulate import run_simulation

    return run_simulation(load_scenario(scenario_path(name)))


@functools.cache
def reference_run(name: str):
    """The numpy/scipy reference run of a paper scenario, computed once per test session."""
    from satfault_drake.reference_sim import simulate_reference

    return simulate_reference(load_scenario(scenario_path(name)), rtol=1e-9, atol=1e-11)


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    return RobotModel(RobotConfig())
