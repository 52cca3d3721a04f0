"""The real-time loop's clock: waiting for a wall-clock deadline, and when a command that
arrives within a period applies.

A deadline is kept by sleeping until ``spin_s`` before it (the operating system's sleep
wakes late by tens of microseconds, more on a loaded machine) and spinning the rest of the
way; while waiting, a ``poll`` (the bus's messages, handled without blocking) is called
every ``poll_s``, and the wait ends when it says so. The clock and the sleep are the
caller's, so the logic is tested with a fake clock.
"""

from __future__ import annotations

import time
from collections.abc import Callable

# Sleep until this long before a deadline, then spin [s].
SPIN_S = 200e-6
# While waiting with a poll, the poll's interval [s] (a command is seen this late at most,
# plus the sleep's own lateness).
POLL_S = 50e-6
# The device stops waiting for a period's command this long before the period ends, and
# integrates the arm to the next tick [s]: a command arriving later applies from that tick.
GUARD_S = 250e-6


class Pacer:
    """Waits for wall-clock deadlines (the clock's seconds)."""

    def __init__(
        self,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
        spin_s: float = SPIN_S,
        poll_s: float = POLL_S,
    ) -> None:
        self.clock, self.sleep = clock, sleep
        self.spin_s, self.poll_s = spin_s, poll_s

    def wait_until(self, deadline: float, poll: Callable[[], bool] | None = None) -> bool:
        """Returns at ``deadline``, or earlier once ``poll()`` is true.

        Args:
            deadline: The clock's time to return at.
            poll: Called before each sleep and during the spin; the wait ends when it
                returns True.

        Returns:
            True if ``poll`` ended the wait, False at the deadline (the clock at or past it).
        """
        while True:
            if poll is not None and poll():
                return True
            left = deadline - self.clock()
            if left <= 0.0:
                return False
            if left > self.spin_s:
                nap = left - self.spin_s
                self.sleep(nap if poll is None else min(nap, self.poll_s))


def application_time(release: float, clock0: float, now_t: float, t_next: float) -> float:
    """The device time from which a command released at wall time ``release`` applies.

    In real time a command applies when it arrives (when the injected delay releases it):
    at the device time of its release, ``release - clock0``, but never before the arm's
    simulated time ``now_t`` (the arm is not integrated backwards: a command that came
    while the device was busy applies from when the device took it) nor past ``t_next``,
    the tick the arm is being integrated to.

    Args:
        release: The wall time the command became usable [s, the pacer's clock].
        clock0: The wall time of device time 0 [s].
        now_t: The arm's simulated time [s].
        t_next: The next tick's time [s].

    Returns:
        The device time in [now_t, t_next] from which the command applies [s].
    """
    return min(max(release - clock0, now_t), max(now_t, t_next))
