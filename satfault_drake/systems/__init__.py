"""The blocks. Each module holds one block's equation and its ``declare(setup)`` function,
which takes a :class:`~satfault_drake.systems.block.Setup` (the scenario and the arm) and
returns the :class:`~satfault_drake.systems.block.Block`; :func:`build` makes a Drake system
of it on a backend."""

from __future__ import annotations

from pydrake.systems.framework import System

from satfault_drake.systems.backends import BACKENDS, Backend, backend_of
from satfault_drake.systems.block import Block, Setup, State, Switch

# The backends that build a block their own way (neither fusing blocks nor an alias): the
# forms a declared block is generated in (the fused backends compose symbolic ones).
BLOCK_BACKENDS = {k: b for k, b in BACKENDS.items() if not (b.fuses or b.choices)}


__all__ = [
    "BACKENDS",
    "BLOCK_BACKENDS",
    "Backend",
    "Block",
    "Setup",
    "State",
    "Switch",
    "build",
    "build_block",
]


def build_block(
    block: Block, backend: str | Backend = "symbolic", continuous: bool = True
) -> System:
    """The block as a Drake system on a backend.

    Args:
        block: the declared block.
        backend: a backend of :data:`BACKENDS` or its name: ``python`` (a Python
            LeafSystem calling its equation) or ``symbolic`` (C++ systems of its equation's
            expressions); ``fused`` and ``compiled`` fuse the controller's blocks into one
            system when a diagram is built, so a block alone is built as ``symbolic`` for
            them.
        continuous: whether the diagram it goes into has continuous state (the symbolic
            systems then carry a constant one, see systems/symbolic.py).

    Returns:
        The system.

    Raises:
        ValueError: an unknown backend name.
        Exception: whatever the block's equation raises when ``symbolic`` writes it out as
            expressions (nothing of its own).
    """
    return backend_of(backend).build(block, continuous)


build = build_block  # (the package's own name for it)
