"""``satfault control``: the controller's process of a scenario's closed loop over LCM.

Its options and its handler are ``satfault device``'s (device.py): the two processes are the
two ends of one contract (satfault_drake/device/messages.py).
"""

from __future__ import annotations

import argparse

from satfault_drake.cli.device import add_role


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault control`` (its options, its handler) to the subcommands ``sub``."""
    add_role(
        sub, "control", "the controller process: the scenario's law over LCM, at the servo rate"
    )
