"""satfault-drake: adaptive tracking control under actuator saturation and partial loss of
effectiveness (Ngo & Liu, JDSMC 2024) as Drake block diagrams.

The public API: :func:`load_scenario`, :func:`build_diagram`, :func:`simulate`.
"""

from satfault_drake.diagram import BuiltDiagram, build_diagram
from satfault_drake.scenario import Scenario, ScenarioError, load_scenario
from satfault_drake.simulate import RunResult, load_log, simulate

__all__ = [
    "BuiltDiagram",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "build_diagram",
    "load_log",
    "load_scenario",
    "simulate",
]
