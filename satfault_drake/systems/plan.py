"""The one path from a block's expressions to systems, shared by every backend of expressions.

A block's equation, called on symbolic variables, gives expressions and the shared values of
:class:`~satfault_drake.ops.StagedOps` (its stages). The planner stages them: a :class:`Plan`
is levels of shared values (variables standing for expressions, each level reading only the
levels before it and the inputs) and the finals, the expressions the systems output. The
emitters turn a plan into systems: :func:`emit_chain`, one ``SymbolicVectorSystem`` per level
and one for the finals, each passing on the variables a later one reads (``symbolic`` and
``fused``); :func:`satfault_drake.systems.compiled.c_source`, one C function (``compiled``).
Two planners make the levels: :func:`stage_plan`, a level per stage, as the block wrote them
(a symbolic block), and :func:`shared_plan`, only the values the finals need, the cheap and
once-read ones written into their readers, grouped by depth (the fused controller).

The state a block keeps is written here once too: its memory z = x − x0 (:func:`memory`:
the systems' state, or held values, start at 0 with no context set-up), a sampled state's
next z (:func:`next_sample`), a switch's hold (:func:`switch_hold`), and the constant state
a stateless system carries in a diagram with continuous state (:func:`svs`).
"""

from __future__ import annotations

import collections
import dataclasses as dc
import math
import re
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.primitives import SymbolicVectorSystem, ZeroOrderHold

from satfault_drake.ops import as_expression, expressions
from satfault_drake.systems.block import State, Switch

# A shared value read at k places is written into its readers when (k - 1) evaluations of
# its expression cost at most this many nodes (_cost): repeating a few nodes costs less than
# the variable it would otherwise be, copied into each later system's environment at every
# evaluation and looked up there (README, Performance).
INLINE_COST = 20
# A variable's name in an expression's text: name(index), as MakeVectorVariable names them.
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\(\d+\)")

Level = list[tuple[sym.Variable, sym.Expression]]


@dc.dataclass
class Plan:
    """Levels of shared values (each reads only the levels before it and the inputs), then
    the finals."""

    levels: list[Level]
    finals: list[sym.Expression]


# ---- state ------------------------------------------------------------------------------


def memory(name: str, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A state's memory: the variables z = x − x0 (a system's state or held values, whose
    default is 0, so x(0) = x0 with no context set-up) and the expressions x = z + x0."""
    z = sym.MakeVectorVariable(x0.size, name)
    return z, expressions(z) + x0


def next_sample(ops: Any, state: State, x: np.ndarray, rate: Any, x0: np.ndarray) -> np.ndarray:
    """A sampled state's next memory z[k+1] = x[k+1] − x0: forward Euler x + T ẋ (a
    ``difference`` state: the equation's value itself), its ``post_update`` applied."""
    step = rate if state.difference else x + state.period * rate
    return (state.post_update(ops, step) if state.post_update else step) - x0


def switch_hold(switch: Switch) -> ZeroOrderHold:
    """The hold that samples a switch's flag once, at ``switch.at`` (its period is
    :attr:`Switch.hold_period`, beyond any run)."""
    return ZeroOrderHold(switch.hold_period, 1, offset_sec=switch.at)


# ---- planners ---------------------------------------------------------------------------


def stage_plan(stages: Sequence[tuple[np.ndarray, np.ndarray]], finals: Sequence) -> Plan:
    """A level per stage of :class:`~satfault_drake.ops.StagedOps`, in order, as written."""
    levels = [list(zip(variables, exprs, strict=True)) for variables, exprs in stages]
    return Plan(levels, [as_expression(e) for e in finals])


def shared_plan(
    stages: Sequence[tuple[np.ndarray, np.ndarray]],
    finals: Sequence[sym.Expression],
    available: Sequence[sym.Variable],
    variables_of: dict[int, set[int]] | None = None,
) -> Plan:
    """The shared values the ``finals`` need from the ``available`` variables, grouped by
    depth (a value is one level above the deepest value it reads), and the finals.

    A value read at one place only, or one cheap enough to repeat (:data:`INLINE_COST`), is
    written into its readers: it then costs no variable and no level, and each variable a
    level passes on is copied into every later system's environment at every evaluation.

    Args:
        stages: the shared values, (variables, expressions), each reading only earlier ones.
        finals: the values wanted.
        available: the variables given (the inputs).
        variables_of: the ids of the variables each stage's expression reads, by the id of
            the stage's variable: filled here, and read by a later plan of the same stages
            (an id names one variable of the process, so one expression).

    Returns:
        The plan.
    """
    defs: dict[int, tuple[sym.Variable, sym.Expression]] = {}
    for variables, exprs in stages:  # a stage reads only earlier stages
        for v, e in zip(variables, exprs, strict=True):
            defs[v.get_id()] = (v, e)
    have = {v.get_id() for v in available}
    wanted = set(defs) - have  # the stages a value may read
    known = {} if variables_of is None else variables_of

    def reads(e: sym.Expression) -> set[int]:
        return set(map(_ID, e.GetVariables())) & wanted

    def reads_stage(i: int) -> set[int]:
        ids = known.get(i)
        if ids is None:
            ids = known[i] = set(map(_ID, defs[i][1].GetVariables()))
        return ids & wanted

    needed: set[int] = set()
    todo = [i for f in finals for i in reads(f)]
    while todo:
        i = todo.pop()
        if i not in needed:
            needed.add(i)
            todo.extend(reads_stage(i))
    readers = [defs[i][1] for i in needed] + list(finals)
    # each variable's occurrences in the readers' text, one pass over it
    names = collections.Counter(m for e in readers for m in _NAME.findall(str(e)))
    occurrences = {i: names[str(defs[i][0])] for i in needed}
    inlined: dict[int, sym.Expression] = {}
    exprs: dict[int, sym.Expression] = {}
    for i in (i for i in defs if i in needed):  # in definition order
        exprs[i] = _substitute(defs[i][1], reads_stage(i), inlined, defs)
        k = occurrences[i]
        if k == 1 or (k - 1) * _cost(exprs[i], INLINE_COST // max(k - 1, 1)) <= INLINE_COST:
            inlined[i] = exprs[i]
    out = [_substitute(f, reads(f), inlined, defs) for f in finals]
    kept = {i: exprs[i] for i in exprs if i not in inlined}
    depth: dict[int, int] = {}

    def depth_of(i: int) -> int:
        if i not in depth:
            depth[i] = 1 + max((depth_of(j) for j in reads(kept[i])), default=0)
        return depth[i]

    for i in kept:
        depth_of(i)
    top = max(depth.values(), default=0)
    levels = [[(defs[i][0], kept[i]) for i in kept if depth[i] == d] for d in range(1, top + 1)]
    return Plan(levels, out)


_ID = sym.Variable.get_id


def _cost(e: sym.Expression, limit: float = math.inf) -> float:
    """The nodes Drake's interpreter visits to evaluate ``e`` (a shared subtree at each of its
    occurrences), a product's factors counted again (each is a std::pow call); counted up to
    just above ``limit`` only (a larger expression's cost is then some number above it)."""
    cost, todo = 0, [e]
    while todo and cost <= limit:
        e = todo.pop()
        kind = e.get_kind()
        if kind in (sym.ExpressionKind.Var, sym.ExpressionKind.Constant):
            cost += 1
            continue
        _, args = e.Unapply()
        cost += 1 + (len(args) - 1 if kind == sym.ExpressionKind.Mul else 0)
        todo.extend(a for a in args if isinstance(a, sym.Expression))
    return cost


def _substitute(
    e: sym.Expression, reads: set[int], inlined: dict[int, sym.Expression], defs: dict
) -> sym.Expression:
    """``e`` with the inlined values it reads written in, in the order they were made (a
    fixed order: the same expressions, to the sign of a zero, in every build, so the same
    generated C and the compiled library's cache entry)."""
    for i in sorted(reads):
        if i in inlined:
            e = e.Substitute(defs[i][0], inlined[i])
    return e


# ---- the symbolic emitter ---------------------------------------------------------------


def svs(
    name: str,
    inputs: Sequence[sym.Variable],
    outputs: Sequence,
    *,
    time: sym.Variable | None = None,
    state: np.ndarray | None = None,
    dynamics: Sequence | None = None,
    constant: bool = True,
) -> SymbolicVectorSystem:
    """One SymbolicVectorSystem of the ``outputs`` from the ``inputs`` (and ``time``, and the
    ``state`` with ż = ``dynamics``). A stateless one carries, with ``constant``, one constant
    state: Drake 1.51 asks every SymbolicVectorSystem of a diagram with continuous state for
    its time derivatives, and a system without state fails that check; ż = 0 changes nothing
    it computes."""
    if state is None and constant:
        state = sym.MakeVectorVariable(1, f"{name}_constant")
        dynamics = [0.0]
    kwargs: dict[str, Any] = {}
    if time is not None:
        kwargs["time"] = time
    if state is not None:
        kwargs["state"] = state
        kwargs["dynamics"] = np.array([as_expression(e) for e in dynamics])  # type: ignore[union-attr]
    if len(inputs):
        kwargs["input"] = np.array(inputs)
    system = SymbolicVectorSystem(output=np.array([as_expression(e) for e in outputs]), **kwargs)
    system.set_name(name)
    return system


def emit_chain(
    builder: Any,
    plan: Plan,
    carried: Sequence[sym.Variable],
    names: Callable[[int | None], str],
    *,
    time: sym.Variable | None = None,
    constant: bool = True,
    state: np.ndarray | None = None,
    dynamics: Sequence | None = None,
) -> tuple[SymbolicVectorSystem, SymbolicVectorSystem]:
    """The plan as a chain of SymbolicVectorSystems added to ``builder``: a system per level,
    fed by the one before it (the first by the ``carried`` variables, the caller's to wire),
    each passing on, with its own values, those of its inputs a later system reads (a
    symbolic system's cost grows with the variables it is fed, so each is fed only those),
    then one system for the finals (with the ``state``, ż = ``dynamics``).

    Args:
        builder: the builder the systems are added to.
        plan: the levels and the finals.
        carried: the variables the first system's one input port carries, in order.
        names: each system's name, by its level's index (None: the finals' system).
        time: the time variable the expressions read (None: none).
        constant: whether the diagram has continuous state (see :func:`svs`).
        state: the finals' system's state variables (None: none).
        dynamics: their rates.

    Returns:
        (the first system, the last), the caller wiring the first's input and the last's
        output.
    """
    last = [*plan.finals, *(as_expression(e) for e in (dynamics if dynamics is not None else []))]
    read = {v.get_id() for e in last for v in e.GetVariables()}
    later: list[set[int]] = []
    for level in reversed(plan.levels):  # the variables read after each level
        later.append(set(read))
        read |= {v.get_id() for _, e in level for v in e.GetVariables()}
    later.reverse()
    carried, first, source = list(carried), None, None
    for k, level in enumerate(plan.levels):
        keep = [v for v in carried if v.get_id() in later[k]]
        values = [*(sym.Expression(v) for v in keep), *(e for _, e in level)]
        system = svs(names(k), carried, values, time=time, constant=constant)
        builder.AddSystem(system)
        if source is not None:
            builder.Connect(source, system.get_input_port())
        first = first or system
        source, carried = system.get_output_port(), keep + [v for v, _ in level]
    system = svs(
        names(None), carried, plan.finals, time=time, state=state, dynamics=dynamics,
        constant=constant,
    )  # fmt: skip
    builder.AddSystem(system)
    if source is not None:
        builder.Connect(source, system.get_input_port())
    return first or system, system
