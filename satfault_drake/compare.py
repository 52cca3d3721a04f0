"""Compares two run logs signal by signal on the same time grid.

    result = compare_logs(load_log("runs/a"), load_log("runs/b"), atol={"q": 1e-9}, default_atol=0)
    print(format_report(result))
    assert result.passed, format_report(result)

``b`` is the reference: an element passes when ``|a − b| <= atol + rtol·|b|`` (NumPy's
``isclose`` convention). Non-finite values are equal only when both logs hold the same value
(the same inf, or both nan) at the same place; any other non-finite value fails its signal. The
grid ``t`` is not a signal: the logs must have the same signals, the same shapes and the same
times (within :data:`GRID_ATOL`), or :class:`LogMismatchError` says what differs.

The same code serves ``satfault compare`` and the golden-log tests.
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Mapping

import numpy as np

from satfault_drake.files import BadInput

# Two time grids are the same when their samples differ by no more than this [s].
GRID_ATOL = 1e-9

# Signals whose scale is the run's own, read relatively by `satfault compare`: the Lyapunov
# function V holds e^{K‖ξ‖} (K = 100 in the paper's gains), so it spans tens of decades over a
# run, and an absolute tolerance meant for q or τ says nothing of it.
RELATIVE_SIGNALS = ("V",)


class LogMismatchError(BadInput):
    """Two logs that cannot be compared (different signals, shapes or time grids)."""


@dc.dataclass(frozen=True)
class SignalDiff:
    """How one signal of two logs differs.

    ``max_abs`` is the largest |a − b| (inf when a non-finite value is not matched). ``ratio`` is
    the largest |a − b| / (atol + rtol·|b|) over the elements (0/0 counts as 0, x/0 as inf): the
    signal passes when ``ratio <= 1``. ``row``, ``col``, ``time``, ``a`` and ``b`` locate the
    element with that largest ratio (on ties, such as every difference under a zero tolerance,
    the one with the largest |a − b|; for rtol = 0 it is where ``max_abs`` occurs); they are
    None for an empty log or when both logs are equal there.
    ``nonfinite_mismatches`` counts the elements where a non-finite value is not matched.
    """

    name: str
    max_abs: float
    ratio: float
    atol: float
    rtol: float
    passed: bool
    row: int | None = None
    col: int | None = None
    time: float | None = None
    a: float | None = None
    b: float | None = None
    nonfinite_mismatches: int = 0

    @property
    def index(self) -> tuple[int, ...] | None:
        """The (row, column) of the worst element, (row,) for a 1-D signal, None if none."""
        if self.row is None:
            return None
        return (self.row,) if self.col is None else (self.row, self.col)


@dc.dataclass(frozen=True)
class CompareResult:
    """The per-signal differences of two logs, in the logs' signal order."""

    signals: dict[str, SignalDiff]
    n_samples: int

    @property
    def passed(self) -> bool:
        """True when every signal is within its tolerance."""
        return all(d.passed for d in self.signals.values())

    @property
    def failed(self) -> list[str]:
        """The names of the signals out of tolerance."""
        return [name for name, d in self.signals.items() if not d.passed]

    @property
    def worst(self) -> SignalDiff | None:
        """The signal with the largest deviation/tolerance ratio.

        Ties (such as several signals at ratio inf under a zero tolerance) go to the larger
        ``max_abs``, then to the first signal.
        """
        best: SignalDiff | None = None
        for d in self.signals.values():
            if best is None or (d.ratio, d.max_abs) > (best.ratio, best.max_abs):
                best = d
        return best


def _tolerance(
    atol: Mapping[str, float] | float, default_atol: float, names: list[str]
) -> dict[str, float]:
    if isinstance(atol, Mapping):
        unknown = sorted(set(atol) - set(names))
        if unknown:
            raise LogMismatchError(
                f"tolerance for unknown signal(s) {', '.join(unknown)}; "
                f"the logs' signals: {', '.join(names)}"
            )
        tol = {name: float(atol.get(name, default_atol)) for name in names}
    else:
        tol = dict.fromkeys(names, float(atol))
    for name, value in tol.items():
        if not (math.isfinite(value) and value >= 0):
            raise LogMismatchError(f"tolerance of {name}: {value!r}; must be finite and >= 0")
    return tol


def _check_grids(a: Mapping[str, np.ndarray], b: Mapping[str, np.ndarray]) -> np.ndarray:
    for label, log in (("A", a), ("B", b)):
        if "t" not in log:
            raise LogMismatchError(f"log {label} has no time grid 't'")
    ta = np.asarray(a["t"], dtype=float)
    tb = np.asarray(b["t"], dtype=float)
    if ta.ndim != 1 or tb.ndim != 1:
        raise LogMismatchError(f"'t' must be 1-D; got shapes {ta.shape} and {tb.shape}")
    if ta.shape != tb.shape:
        span = ""
        if ta.size and tb.size:
            span = f" (A: {ta[0]:g} to {ta[-1]:g} s, B: {tb[0]:g} to {tb[-1]:g} s)"
        raise LogMismatchError(
            f"different time grids: A has {ta.size} samples, B has {tb.size}{span}"
        )
    if ta.size:
        dev = np.abs(ta - tb)
        if not np.all(dev <= GRID_ATOL):  # also catches non-finite times
            k = int(np.argmax(~(dev <= GRID_ATOL)))
            raise LogMismatchError(
                f"different time grids: sample {k} is at t = {ta[k]!r} s in A and {tb[k]!r} s in B"
            )
    return ta


def _compare_signal(
    name: str, a: np.ndarray, b: np.ndarray, t: np.ndarray, atol: float, rtol: float
) -> SignalDiff:
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise LogMismatchError(f"signal {name}: shape {a.shape} in A, {b.shape} in B")
    if a.ndim not in (1, 2) or a.shape[0] != t.size:
        raise LogMismatchError(
            f"signal {name}: shape {a.shape} does not fit the grid of {t.size} samples"
        )
    if a.size == 0:
        return SignalDiff(name, 0.0, 0.0, atol, rtol, True)
    finite = np.isfinite(a) & np.isfinite(b)
    same_nonfinite = ~finite & ((a == b) | (np.isnan(a) & np.isnan(b)))
    bad_nonfinite = ~finite & ~same_nonfinite
    with np.errstate(invalid="ignore", divide="ignore"):
        diff = np.where(finite, np.abs(a - b), 0.0)
        allowed = atol + rtol * np.where(finite, np.abs(b), 0.0)
        ratio = np.where(diff == 0.0, 0.0, diff / allowed)  # x/0 = inf
    ratio = np.where(bad_nonfinite, np.inf, ratio)
    diff = np.where(bad_nonfinite, np.inf, diff)
    worst_ratio = float(ratio.max())
    # The element of the largest ratio; among equal ratios (all inf under a zero tolerance),
    # the one of the largest |a - b|, so that the location is that of the largest deviation.
    flat = int(np.argmax(np.where(ratio == worst_ratio, diff, -1.0)))
    max_abs = float(diff.max())
    if worst_ratio == 0.0:
        return SignalDiff(name, max_abs, 0.0, atol, rtol, True)
    index = np.unravel_index(flat, a.shape)
    row = int(index[0])
    col = int(index[1]) if a.ndim == 2 else None
    return SignalDiff(
        name=name,
        max_abs=max_abs,
        ratio=worst_ratio,
        atol=atol,
        rtol=rtol,
        passed=worst_ratio <= 1.0,
        row=row,
        col=col,
        time=float(t[row]),
        a=float(a[index]),
        b=float(b[index]),
        nonfinite_mismatches=int(bad_nonfinite.sum()),
    )


def compare_logs(
    a: Mapping[str, np.ndarray],
    b: Mapping[str, np.ndarray],
    atol: Mapping[str, float] | float,
    rtol: float = 0.0,
    *,
    default_atol: float = 0.0,
    rtol_signals: Mapping[str, float] | None = None,
) -> CompareResult:
    """Compares log ``a`` with the reference log ``b``, signal by signal.

    Args:
        a: The log to check, signal name to array, with its time grid ``t``.
        b: The reference log, with the same signals, shapes and time grid.
        atol: One absolute tolerance for every signal, or a mapping from signal name to its
            tolerance (signals it leaves out get ``default_atol``).
        rtol: A tolerance relative to ``|b|``, for every signal.
        default_atol: The absolute tolerance of the signals ``atol`` leaves out.
        rtol_signals: Relative tolerances of single signals, in place of ``rtol``.

    Returns:
        The per-signal differences; ``passed`` when every signal is within its tolerance.

    Raises:
        LogMismatchError: The logs have different signals, shapes or time grids, a tolerance
            names a signal the logs lack, or a tolerance is negative or not finite.
    """
    for label, value in [("rtol", rtol), *(rtol_signals or {}).items()]:
        if not (math.isfinite(value) and value >= 0):
            raise LogMismatchError(f"rtol of {label}: {value!r}; must be finite and >= 0")
    t = _check_grids(a, b)
    names_a = [k for k in a if k != "t"]
    names_b = [k for k in b if k != "t"]
    only_a = sorted(set(names_a) - set(names_b))
    only_b = sorted(set(names_b) - set(names_a))
    if only_a or only_b:
        parts = []
        if only_a:
            parts.append(f"only in A: {', '.join(only_a)}")
        if only_b:
            parts.append(f"only in B: {', '.join(only_b)}")
        raise LogMismatchError(f"different signals ({'; '.join(parts)})")
    tol = _tolerance(atol, default_atol, names_a)
    relative = dict(rtol_signals or {})
    unknown = sorted(set(relative) - set(names_a))
    if unknown:
        raise LogMismatchError(f"relative tolerance for unknown signal(s) {', '.join(unknown)}")
    signals = {
        name: _compare_signal(name, a[name], b[name], t, tol[name], relative.get(name, rtol))
        for name in names_a
    }
    return CompareResult(signals=signals, n_samples=int(t.size))


def _fmt_tol(d: SignalDiff) -> str:
    return f"{d.atol:.3g}" + (f" + {d.rtol:.3g}·|b|" if d.rtol else "")


def _fmt_where(d: SignalDiff) -> str:
    if d.index is None:
        return ""
    idx = ", ".join(str(i) for i in d.index)
    return f" at t = {d.time:.6g} s [{idx}] (A {d.a:.10g}, B {d.b:.10g})"


def format_report(result: CompareResult) -> str:
    """A human-readable report: one line per signal, then the worst signal and the verdict."""
    width = max((len(name) for name in result.signals), default=4)
    lines = []
    for name, d in result.signals.items():
        verdict = "ok  " if d.passed else "FAIL"
        extra = (
            f"; {d.nonfinite_mismatches} unmatched non-finite value(s)"
            if d.nonfinite_mismatches
            else ""
        )
        lines.append(
            f"{verdict} {name:<{width}}  max |A-B| = {d.max_abs:.3e}  tol {_fmt_tol(d)}  "
            f"ratio {d.ratio:.3g}{_fmt_where(d)}{extra}"
        )
    worst = result.worst
    if worst is None:
        lines.append("no signals to compare")
    elif worst.ratio == 0.0:
        lines.append(f"worst: none, every signal is identical ({result.n_samples} samples)")
    else:
        gap = math.nan if worst.a is None or worst.b is None else worst.a - worst.b
        finite = math.isfinite(gap)
        what = (
            f"|A-B| = {abs(gap):.3e}, {worst.ratio:.3g} times its tolerance {_fmt_tol(worst)}"
            if finite
            else "a non-finite value differs"
        )
        lines.append(f"worst: {worst.name}: {what}{_fmt_where(worst)}")
    failed = result.failed
    if failed:
        lines.append(
            f"DIFFERENT: {len(failed)} of {len(result.signals)} signals out of tolerance "
            f"({', '.join(failed)})"
        )
    else:
        lines.append(f"EQUAL within tolerance: {len(result.signals)} signals")
    return "\n".join(lines)
