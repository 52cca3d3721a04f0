"""The blocks. Each module holds one block's equation and its ``declare(setup)`` function,
which takes a :class:`~satfault_drake.systems.block.Setup` (the scenario and the arm) and
returns the :class:`~satfault_drake.systems.block.Block`; :func:`build` makes a Drake system
of it on a backend."""

from __future__ import annotations

from pydrake.systems.framework import System

from satfault_drake.systems.block import Block, Setup, State, Switch, python_system
from satfault_drake.systems.symbolic import symbolic_system

# The two forms a declared block is generated in (the fused backend composes symbolic ones).
BACKENDS = {"python": python_system, "symbolic": symbolic_system}


__all__ = ["BACKENDS", "Block", "Setup", "State", "Switch", "build", "build_block"]


def build_block(block: Block, backend: str = "symbolic", continuous: bool = True) -> System:
    """The block as a Drake system on a backend.

    Args:
        block: the declared block.
        backend: ``python`` (a Python LeafSystem calling its equation) or ``symbolic`` (C++
            systems of its equation's expressions); ``fused`` and ``compiled`` fuse the
            controller's blocks into one system when a diagram is built, so a block alone is
            built as ``symbolic`` for them.
        continuous: whether the diagram it goes into has continuous state (the symbolic
            systems then carry a constant one, see systems/symbolic.py).

    Returns:
        The system.

    Raises:
        Exception: whatever the block's equation raises when ``symbolic`` writes it out as
            expressions (nothing of its own).
    """
    # The fused backend fuses the controller's blocks (systems/fused.py); a block it leaves
    # apart is a symbolic one.
    if backend == "python":
        return BACKENDS["python"](block)
    return symbolic_system(block, continuous)


build = build_block  # (the package's own name for it)
