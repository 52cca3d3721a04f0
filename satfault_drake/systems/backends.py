"""The backends: each one :class:`Backend` value, all in one table, :data:`BACKENDS`.

A backend says how a declared block (:class:`~satfault_drake.systems.block.Block`) becomes
Drake systems: a Python ``LeafSystem`` calling its equation (``python``), C++ systems of its
expressions (``symbolic``), or, for the controller's blocks together, one fused controller
(``fused``, :mod:`satfault_drake.systems.fused`), its loop compiled to machine code
(``compiled``, :mod:`satfault_drake.systems.compiled`). ``fastest`` is an alias: the first of
its choices this machine can run. The rest of the package asks the value (``backend.fuses``,
``backend.available()``, ``BACKENDS[name]``...) and never compares a backend's name: adding a
backend is a value here (and, when it emits systems another way, its emitter in this
package).
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable
from typing import Any

from pydrake.systems.framework import DiagramBuilder, System

from satfault_drake.systems.block import Block, python_system
from satfault_drake.systems.compiled import NO_COMPILER, compiler
from satfault_drake.systems.fused import FusedController, fused_system
from satfault_drake.systems.symbolic import symbolic_system


def _needs_compiler() -> str | None:
    return None if compiler() is not None else "no C compiler found"


@dc.dataclass(frozen=True)
class Backend:
    """One backend: how it builds a block and the controller, and what it needs."""

    name: str  # the scenario's ``backend`` value
    # How a block alone is built, ``(block, continuous) -> System`` (``continuous``: whether
    # the diagram it goes into has continuous state). A fusing backend builds the blocks it
    # leaves out of the fused controller (the device's effects, a user's extra blocks) so.
    block: Callable[[Block, bool], System] = symbolic_system
    # Fuses the controller's blocks (and the monitor) into one system (systems/fused.py).
    fuses: bool = False
    # The fused loop and readouts as compiled C (systems/compiled.py): needs a C compiler.
    compiles: bool = False
    # Built of the blocks' symbolic expressions: an arm's regressor needs a symbolic form.
    expressions: bool = True
    # What this machine lacks to run it (a short reason), None when nothing: the check.
    missing: Callable[[], str | None] = lambda: None
    # The error that refuses a scenario naming it where it cannot run (``missing``).
    refusal: str = ""
    # An alias: the backends it stands for, in order of preference (the first available).
    choices: tuple[str, ...] = ()
    # What the missing requirement is for, in the alias's note ("for compiled (...)").
    needs: str = ""

    def available(self) -> bool:
        """Whether this machine can run it (``fastest``: always, on one of its choices)."""
        return self.resolve()[0].missing() is None

    def resolve(self) -> tuple[Backend, str | None]:
        """The backend this one runs on: itself, or for an alias the first of its choices
        this machine can run (else the last), with a one-line note when that is not the
        first.

        Returns:
            (the backend, the note or None).
        """
        if not self.choices:
            return self, None
        options = [BACKENDS[name] for name in self.choices]
        chosen = next((b for b in options if b.missing() is None), options[-1])
        if chosen is options[0]:
            return chosen, None
        first = options[0]
        return chosen, (
            f"backend: {self.name} runs on {chosen.name}: {first.missing()} for {first.name}"
            f"{f' ({first.needs})' if first.needs else ''}"
        )

    def build(self, block: Block, continuous: bool = True) -> System:
        """The block alone as a Drake system on this backend.

        Args:
            block: the declared block.
            continuous: whether the diagram it goes into has continuous state.

        Returns:
            The system.
        """
        return self.block(block, continuous)

    def controller(
        self,
        blocks: list[Block],
        sources: dict[str, str],
        period: float | None,
        continuous: bool,
        signals: tuple[str, ...] | None,
        *,
        builder: DiagramBuilder,
        **options: Any,
    ) -> FusedController:
        """The controller's blocks as one fused controller on this (fusing) backend, its
        systems added to ``builder`` (:func:`~satfault_drake.systems.fused.fused_system`,
        compiled when the backend ``compiles``).

        Args:
            blocks: the blocks to fuse.
            sources: the law's "block.port" sources of the signals.
            period: the sampled time model's period (None: continuous).
            continuous: whether the diagram has continuous state.
            signals: the signals its readout computes (None: all).
            builder: the closed loop's builder.
            **options: the other options of ``fused_system`` (``log_sources``).

        Returns:
            The fused controller.

        Raises:
            ValueError: the backend does not fuse.
        """
        if not self.fuses:
            raise ValueError(f"backend {self.name} does not fuse the controller's blocks")
        return fused_system(
            blocks, sources, period, continuous, signals, self.compiles, builder=builder, **options
        )


def _python(block: Block, continuous: bool) -> System:
    return python_system(block)


# The one table of backends, by name (the scenario's ``backend`` values, in this order).
BACKENDS: dict[str, Backend] = {
    b.name: b
    for b in (
        Backend("symbolic"),
        Backend("python", block=_python, expressions=False),
        Backend("fused", fuses=True),
        Backend(
            "compiled",
            fuses=True,
            compiles=True,
            missing=_needs_compiler,
            refusal=NO_COMPILER,
            needs="cc, gcc or clang on the PATH, or $CC",
        ),
        Backend("fastest", choices=("compiled", "fused")),
    )
}


def backend_of(backend: str | Backend) -> Backend:
    """The :class:`Backend` a name stands for (a Backend is itself).

    Args:
        backend: a name of :data:`BACKENDS`, or a Backend.

    Returns:
        The backend.

    Raises:
        ValueError: an unknown name, one line naming the allowed ones.
    """
    if isinstance(backend, Backend):
        return backend
    if backend not in BACKENDS:
        raise ValueError(f"backend: {backend!r} is not allowed; one of {', '.join(BACKENDS)}")
    return BACKENDS[backend]
