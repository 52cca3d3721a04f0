"""``satfault compare``: two run logs compared signal by signal."""

from __future__ import annotations

import argparse
import math

from satfault_drake.cli.common import EXIT_DIFFERENT, EXIT_OK, CliError, subparser
from satfault_drake.files import read_log


def _parse_signal_tolerances(items: list[str]) -> dict[str, float]:
    tol: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not sep or not name.strip() or not (math.isfinite(value) and value >= 0):
            raise CliError(f"--atol-signal {item!r}: expected NAME=X with X a number >= 0")
        tol[name.strip()] = value
    return tol


def _tolerance_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a number >= 0")
    return value


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault compare`` (its options, its handler) to the subcommands ``sub``."""
    compare = subparser(
        sub,
        "compare",
        "compare two run logs signal by signal",
        "Compares the logs of two runs on the same time grid, signal by signal: prints each "
        "signal's largest deviation, where and when it occurs, and the worst signal. An "
        "element passes when |A - B| <= atol + rtol*|B| (B is the reference); inf and nan are "
        "equal only to the same value at the same place. Exit status: 0 equal within "
        "tolerance, 1 different, 2 bad input (missing log, different signals or time grids).",
        "examples:\n"
        "  satfault run ideal --out runs/a --set duration=1\n"
        "  satfault run ideal --out runs/b --set duration=1\n"
        "  satfault compare runs/a runs/b\n"
        "  satfault compare runs/a/log.npz runs/b/log.npz --atol 1e-9 --atol-signal V=1e-3\n"
        "  satfault compare runs/a runs/b --atol 1e-6 --rtol 1e-9 --atol-signal tau_cmd=1e-4",
    )
    compare.add_argument("a", metavar="A", help="a run folder or its log.npz")
    compare.add_argument("b", metavar="B", help="the reference run folder or its log.npz")
    compare.add_argument(
        "--atol",
        type=_tolerance_arg,
        default=0.0,
        metavar="X",
        help="absolute tolerance of every signal in SI units (default 0: equal); V, whose "
        "scale is the run's own (e^{K|xi|}), reads it as relative unless --atol-signal V=X",
    )
    compare.add_argument(
        "--atol-signal",
        action="append",
        default=[],
        metavar="NAME=X",
        help="absolute tolerance of one signal, overriding --atol (repeatable), e.g. "
        "--atol-signal theta_hat=1e-6",
    )
    compare.add_argument(
        "--rtol",
        type=_tolerance_arg,
        default=0.0,
        metavar="R",
        help="relative tolerance, times |B| (default 0)",
    )
    compare.set_defaults(func=cmd_compare)


def cmd_compare(args: argparse.Namespace) -> int:
    from satfault_drake.compare import RELATIVE_SIGNALS, compare_logs, format_report

    a, b = read_log(args.a), read_log(args.b)
    per_signal = _parse_signal_tolerances(args.atol_signal)
    # A signal of the run's own scale (V) reads --atol as relative, unless given its own.
    relative = {
        name: max(args.atol, args.rtol)
        for name in RELATIVE_SIGNALS
        if name in a and name not in per_signal
    }
    per_signal.update(dict.fromkeys(relative, 0.0))
    result = compare_logs(
        a, b, per_signal, args.rtol, default_atol=args.atol, rtol_signals=relative
    )
    print(f"A = {args.a}\nB = {args.b} (reference)\n{format_report(result)}")
    return EXIT_OK if result.passed else EXIT_DIFFERENT
