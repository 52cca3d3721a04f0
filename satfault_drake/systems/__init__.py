"""The blocks. Each module holds one block's equation and its ``declare`` function, which
takes the scenario's config objects and returns the :class:`~satfault_drake.systems.block.Block`;
:func:`build` makes a Drake system of it on a backend."""

from __future__ import annotations

from pydrake.systems.framework import System

from satfault_drake.systems.block import Block, python_system
from satfault_drake.systems.symbolic import symbolic_system

# The two forms a declared block is generated in (the fused backend composes symbolic ones).
BACKENDS = {"python": python_system, "symbolic": symbolic_system}


def build(block: Block, backend: str = "symbolic", continuous: bool = True) -> System:
    """The block as a Python LeafSystem (``python``) or as C++ systems (``symbolic``);
    ``continuous``: whether the diagram it goes into has continuous state (the symbolic
    systems then carry a constant one, see systems/symbolic.py)."""
    # The fused backend fuses the controller's blocks (systems/fused.py); a block it leaves
    # apart is a symbolic one.
    if backend == "python":
        return BACKENDS["python"](block)
    return symbolic_system(block, continuous)
