"""satfault-drake: adaptive tracking control under actuator saturation and partial loss of
effectiveness (Ngo & Liu, JDSMC 2024) as Drake block diagrams.

The public API: :func:`load_scenario`, :func:`build_diagram` (with ``law=``,
``extra_blocks=`` and ``prebuild=``), :func:`run_simulation` (with ``monitors=``),
:func:`simulate`; a block is declared as a :class:`Block` (its ports, its :class:`State`, its
equation) from a :class:`Setup` and built on any backend by :func:`build_block`; a law is a
:class:`Law` (a bundled one by :func:`resolve_law`); :func:`connect_by_name` wires blocks by port
name. They are imported on first use, so that importing the package (as the ``satfault``
command does before it reads its arguments) does not import Drake: ``satfault --version``
answers at once, and a Ctrl-C while Drake loads is the command's own one-line interruption.
"""

from __future__ import annotations

import importlib
import os
import sys
import types
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from satfault_drake.diagram import BuiltDiagram, build_diagram, connect_by_name
    from satfault_drake.laws import Law, resolve_law, tracking
    from satfault_drake.scenario import DiagonalGains, Scenario, ScenarioError, load_scenario
    from satfault_drake.simulate import RunResult, load_log, run_simulation, simulate
    from satfault_drake.systems import build_block
    from satfault_drake.systems.block import Block, Setup, State, Switch

# A simulation runs in one thread on small matrices, where BLAS's threads never pay; OpenBLAS
# (numpy's and scipy's) keeps them spinning after each call, taking a core from the run (on a
# 2-core machine, 5 % of the 1 kHz run's wall time with scipy imported). One thread, unless the
# user chose otherwise; it takes effect when this package is imported before numpy (the
# `satfault` command, a sweep's workers).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

try:
    __version__ = version("satfault-drake")
except PackageNotFoundError:  # imported from a source tree that is not installed
    __version__ = "unknown"

# Each public name and the module it lives in.
_EXPORTS = {
    "Block": "satfault_drake.systems.block",
    "BuiltDiagram": "satfault_drake.diagram",
    "DiagonalGains": "satfault_drake.scenario",
    "Law": "satfault_drake.laws",
    "Setup": "satfault_drake.systems.block",
    "State": "satfault_drake.systems.block",
    "Switch": "satfault_drake.systems.block",
    "build_block": "satfault_drake.systems",
    "build_diagram": "satfault_drake.diagram",
    "connect_by_name": "satfault_drake.diagram",
    "resolve_law": "satfault_drake.laws",
    "run_simulation": "satfault_drake.simulate",
    "tracking": "satfault_drake.laws",
    "Scenario": "satfault_drake.scenario",
    "ScenarioError": "satfault_drake.scenario",
    "load_scenario": "satfault_drake.scenario",
    "RunResult": "satfault_drake.simulate",
    "load_log": "satfault_drake.simulate",
    "simulate": "satfault_drake.simulate",
}

__all__ = [
    "Block",
    "BuiltDiagram",
    "DiagonalGains",
    "Law",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "Setup",
    "State",
    "Switch",
    "__version__",
    "build_block",
    "build_diagram",
    "connect_by_name",
    "load_log",
    "load_scenario",
    "resolve_law",
    "run_simulation",
    "simulate",
    "tracking",
]


# The public names whose module calls them otherwise.
_ATTRIBUTE: dict[str, str] = {}


class _Package(types.ModuleType):
    """The package's module: its public names resolve on first use.

    ``simulate`` is both a function of the API and the module it lives in; importing the module
    makes Python set the package's attribute to it, which this class keeps from hiding the
    function (the module stays ``sys.modules["satfault_drake.simulate"]``).
    """

    def __getattr__(self, name: str) -> Any:
        module = _EXPORTS.get(name)
        if module is None:
            raise AttributeError(f"module 'satfault_drake' has no attribute {name!r}")
        value = getattr(importlib.import_module(module), _ATTRIBUTE.get(name, name))
        self.__dict__[name] = value
        return value

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _EXPORTS and isinstance(value, types.ModuleType):
            self.__dict__.pop(name, None)  # resolved again, as the function, on next use
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
