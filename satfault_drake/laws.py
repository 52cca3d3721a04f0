"""The control laws: each one value, :class:`Law`, and the three bundled ones.

A law is its blocks (each a ``declare(setup)`` function, see
:class:`~satfault_drake.systems.block.Setup`), in the order the diagram adds them, the sources
of the signals that are not the one output port of their name, the Lyapunov-like monitor of
its run, its own gains config type (only the gains it reads), the warnings its sufficient
conditions give on a scenario, and what the figures say of it. A scenario names a law by a
bundled name (:data:`BUNDLED`) or by its import path, ``controller.law:
my_laws.pd_plus:LAW`` (:func:`resolve_law`); Python can pass one to
:func:`satfault_drake.diagram.build_diagram` (``law=``).

* ``ideal``, law (2): no ξ, Θ̂ of (2), no fault estimate;
* ``aux``, law (5)-(6): the auxiliary filter (5), Θ̂ of (2);
* ``proposed``, (15)-(21): the bumpless-transfer filter (15), Θ̂ of (19) gated by ‖ξ‖, δ̂ of
  (18) and the compensation (16).

Every law's loop starts with the desired trajectory, the task-space reference and the
regressor, and ends with the actuator (3)-(4) (:func:`tracking` composes that for a new law).
"""

from __future__ import annotations

import dataclasses as dc
import functools
import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from satfault_drake.scenario import (
    LAWS,
    AuxGains,
    GainsConfig,
    IdealGains,
    Scenario,
    ScenarioError,
)
from satfault_drake.systems import (
    actuator,
    auxiliary_filter,
    bumpless_transfer_filter,
    controller,
    desired_trajectory,
    fault_compensation,
    fault_estimator,
    lyapunov_monitor,
    parameter_estimator,
    regressor,
    task_space_reference,
)
from satfault_drake.systems.block import Block, Setup

Declare = Callable[[Setup], Block]


def _no_warnings(scenario: Scenario) -> list[str]:
    return []


@dc.dataclass(frozen=True)
class Law:
    """A control law, all a diagram, a run, its checks and its figures need of it.

    Attributes:
        name: how a scenario names it (``controller.law``): a bundled name, or the import path
            ``package.module:NAME`` of this value.
        gains: its gains config type, a dataclass of only the gains it reads (deriving from
            :class:`~satfault_drake.scenario.DiagonalGains` gives the checks of positive
            diagonal gains and of their sizes).
        blocks: its blocks' ``declare(setup)`` functions, in the order they are added; the
            loop's input ports are wired to the signals of their names (``state``: the plant's).
        sources: the "block.port" source of each signal that is not the one output port of its
            name (``{"tau_cmd": "controller.tau_star"}``: the command is τ* itself).
        monitor: the ``declare`` of its run's Lyapunov-like function ``V`` (the log's), an
            observer added after the loop; None logs V as zeros.
        warnings: the scenario's breaches of its sufficient conditions, as one-line warnings.
        label: its name in figures ("law (2)").
        notes: what the figures say of it: ``xi`` (the ξ filter's equation), ``theta`` (Θ̂'s),
            ``V`` (the theorem V is of), ``xi_idle`` (a note when ξ stays 0).
    """

    name: str
    gains: type
    blocks: tuple[Declare, ...]
    sources: dict[str, str] = dc.field(default_factory=dict)
    monitor: Declare | None = None
    warnings: Callable[[Scenario], list[str]] = _no_warnings
    label: str = ""
    notes: dict[str, str] = dc.field(default_factory=dict)

    def declare(self, setup: Setup) -> list[Block]:
        """Its loop's blocks (the monitor apart) declared for ``setup``.

        Args:
            setup: the scenario and the arm.

        Returns:
            The blocks, in the order they are added.
        """
        return [declare(setup) for declare in self.blocks]

    def signals(self, setup: Setup) -> set[str]:
        """The signals its blocks and monitor output (by port name, a source's name too)."""
        blocks = self.declare(setup) + ([self.monitor(setup)] if self.monitor else [])
        out = {*self.sources}
        for block in blocks:
            out |= set(block.outputs) | ({block.state.port} if block.state else set())
        return out


def tracking(*own: Declare) -> tuple[Declare, ...]:
    """A task-space tracking law's blocks: the desired trajectory, the reference (e, s, q̇r,
    q̈r, J) and the regressor Y, then the law's ``own`` blocks, then the actuator (3)-(4)
    that reads the law's ``tau_cmd``.

    Args:
        *own: the law's own blocks' ``declare`` functions.

    Returns:
        The loop's blocks in the order they are added.

    Raises:
        Nothing: the blocks are declared when a diagram is built, and refuse bad gains then.
    """
    return (
        desired_trajectory.declare,
        task_space_reference.declare,
        regressor.declare,
        *own,
        actuator.declare,
    )


def _bad_joints(values: list[float], ok: Callable[[float], bool]) -> list[int]:
    return [i for i, value in enumerate(values) if not ok(value)]


def _aux_warnings(scenario: Scenario) -> list[str]:
    """The conditions the prior work states below (12): K_s > I (a lower bound of
    JᵀK_J J + K_s) and K_ξ − ½(I + K_PᵀK_P) ≥ ½I."""
    g, out = scenario.controller.gains, []
    bad = _bad_joints(g.K_s, lambda k: k > 1.0)
    if bad:
        out.append(f"controller.gains.K_s: {g.K_s} breaks condition (12) K_s > I at joint(s) {bad}")
    excess = [kx - 0.5 * (1.0 + kp**2) for kx, kp in zip(g.K_xi, g.K_P, strict=True)]
    bad = _bad_joints(excess, lambda d: d >= 0.5)
    if bad:
        out.append(
            f"controller.gains.K_xi: {g.K_xi} with K_P = {g.K_P} breaks condition "
            f"K_xi - (I+K_P^2)/2 >= I/2 at joint(s) {bad}"
        )
    return out


def _proposed_warnings(scenario: Scenario) -> list[str]:
    """Conditions (20) K_s > I and (21) K_ξ > ½(I + K_PᵀK_P), and a fault beyond δ̂'s bound."""
    g, out = scenario.controller.gains, []
    bad = _bad_joints(g.K_s, lambda k: k > 1.0)
    if bad:
        out.append(f"controller.gains.K_s: {g.K_s} breaks condition (20) K_s > I at joint(s) {bad}")
    excess = [kx - 0.5 * (1.0 + kp**2) for kx, kp in zip(g.K_xi, g.K_P, strict=True)]
    bad = _bad_joints(excess, lambda d: d > 0)
    if bad:
        out.append(
            f"controller.gains.K_xi: {g.K_xi} with K_P = {g.K_P} breaks condition "
            f"(21) K_xi > (I + K_P^2)/2 at joint(s) {bad}"
        )
    cap = scenario.controller.delta_hat_max
    above = [i for i, d in enumerate(scenario.actuator.delta) if d > cap]
    if above:
        out.append(
            f"actuator.delta: {scenario.actuator.delta} exceeds controller.delta_hat_max = "
            f"{cap:g} at joint(s) {above}: the estimate δ̂ is capped below the fault, so the "
            "run may not track (raise controller.delta_hat_max above it, below 1)"
        )
    return out


IDEAL = Law(
    name="ideal",
    gains=IdealGains,
    blocks=(
        desired_trajectory.declare,
        task_space_reference.declare,
        regressor.declare,
        functools.partial(controller.declare, xi=None),
        functools.partial(parameter_estimator.declare, gated=False),
        actuator.declare,
    ),
    sources={"tau_cmd": "controller.tau_star"},
    monitor=functools.partial(lyapunov_monitor.declare, xi=False, delta=False),
    label="law (2)",
    notes={"theta": "(2)"},
)
AUX = Law(
    name="aux",
    gains=AuxGains,
    blocks=(
        *IDEAL.blocks[:3],
        functools.partial(controller.declare, xi="linear"),
        functools.partial(parameter_estimator.declare, gated=False),
        actuator.declare,
        auxiliary_filter.declare,
    ),
    sources={"tau_cmd": "controller.tau_star"},
    monitor=functools.partial(lyapunov_monitor.declare, xi=True, delta=False),
    warnings=_aux_warnings,
    label="law (6)",
    notes={
        "xi": " of the auxiliary filter (5)",
        "theta": "(2)",
        "xi_idle": "ξ stays 0: filter (5) holds ξ while ‖ξ‖ ≤ ν",
    },
)
PROPOSED = Law(
    name="proposed",
    gains=GainsConfig,
    blocks=(
        *IDEAL.blocks[:3],
        functools.partial(controller.declare, xi="switched"),
        functools.partial(parameter_estimator.declare, gated=True),
        actuator.declare,
        bumpless_transfer_filter.declare,
        fault_estimator.declare,
        fault_compensation.declare,
    ),
    monitor=functools.partial(lyapunov_monitor.declare, xi=True, delta=True),
    warnings=_proposed_warnings,
    label="proposed law (16)",
    notes={
        "xi": " of the bumpless-transfer filter (15)",
        "theta": "(19)",
        "V": " (Theorem 1)",
    },
)

# The bundled laws by name (scenario.LAWS, in the same order).
BUNDLED: dict[str, Law] = {bundled.name: bundled for bundled in (IDEAL, AUX, PROPOSED)}
assert tuple(BUNDLED) == LAWS


def resolve_law(name: str, base_dir: Path | None = None) -> Law:
    """The law ``controller.law`` names: a bundled one, or ``package.module:NAME``, imported
    from the Python path or else from ``base_dir`` (a scenario file's folder).

    Args:
        name: a bundled name or an import path.
        base_dir: the folder a module not on the Python path is looked for in.

    Returns:
        The law.

    Raises:
        ScenarioError: no such law, or the value found is not a :class:`Law`.
    """
    if name in BUNDLED:
        return BUNDLED[name]
    module_name, _, attribute = name.partition(":")
    field = "controller.law"
    try:
        module = _import(module_name, base_dir)
    except ImportError as e:
        raise ScenarioError(f"{field}: {name!r}: cannot import {module_name} ({e})") from None
    except Exception as e:  # the user's module failed while it was imported
        raise ScenarioError(
            f"{field}: {name!r}: importing {module_name} raised {type(e).__name__}: {e}"
        ) from None
    value: Any = getattr(module, attribute, None)
    if not isinstance(value, Law):
        what = "nothing" if value is None else f"a {type(value).__name__}"
        raise ScenarioError(f"{field}: {name!r}: {module_name}.{attribute} is {what}, not a Law")
    return value if value.name == name else dc.replace(value, name=name)


def _import(module_name: str, base_dir: Path | None) -> Any:
    """The module, from the Python path, else with ``base_dir`` put at its front."""
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        top = module_name.split(".")[0]
        if (
            base_dir is None
            or e.name != top
            or not (Path(base_dir) / top).exists()
            and not (Path(base_dir) / f"{top}.py").exists()
        ):
            raise
    sys.path.insert(0, str(base_dir))
    return importlib.import_module(module_name)


def law_of(scenario: Scenario) -> Law:
    """The law of ``scenario.controller.law``.

    Raises:
        ScenarioError: no such law (:func:`resolve_law`).
    """
    return resolve_law(scenario.controller.law)


def condition_warnings(scenario: Scenario, law: Law | None = None) -> list[str]:
    """The gains that break the law's sufficient conditions: warnings, not errors.

    Proposed law: (20) K_s > I and (21) K_ξ > ½(I + K_PᵀK_P). Law (6): the conditions the
    prior work states below (12), K_s > I and K_ξ − ½(I + K_PᵀK_P) ≥ ½I. Law (2): none.

    Args:
        scenario: the scenario.
        law: its law (default: the one ``controller.law`` names).

    Returns:
        One line per breach.
    """
    return (law or law_of(scenario)).warnings(scenario)
