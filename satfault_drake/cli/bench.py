"""``satfault bench``: the Drake diagrams timed against the project's scipy loop."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from satfault_drake.cli.common import (
    EXIT_OK,
    CliError,
    command_line,
    default_out_file,
    paper_scenarios_dir,
    refuse_existing,
    subparser,
    write_outputs,
)
from satfault_drake.files import bundled_dir, parse_set, scenario_file


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault bench`` (its options, its handler) to the subcommands ``sub``."""
    bench = subparser(
        sub,
        "bench",
        "time the Drake diagrams against the project's scipy loop at equal accuracy",
        "For each scenario: the Drake simulation's wall time (median of --repeats runs; build "
        "and imports apart), its integrator statistics and Python callbacks per evaluation, its "
        "max |Δq| against a tight DOP853 reference, and the wall time of the scipy loop "
        "(solve_ivp RK45) at the loosest tolerance that is as accurate; the ratio, the "
        "real-time factor, and the project's speed targets (must and aim) met or not. Prints a "
        "Markdown table and writes the report as JSON. With no scenario: the quick benchmark "
        "(the paper scenarios but law (6), 5 s each, 3 repeats, with rows for the fused and "
        "compiled backends and for the 1 kHz run on a plant discrete at the period); --full: "
        "the five "
        "paper scenarios as their files give them (30 s), with the same rows, 5 repeats. "
        "Progress goes to stderr.",
        "examples:\n  satfault bench --repeats 1 --set duration=0.2 --no-scipy\n"
        "  satfault bench --full --repeats 1 --set duration=0.2 --no-scipy \\\n"
        "      --out runs/bench_full.json\n"
        "  satfault bench fig3_proposed_sat_fault --repeats 2 --set duration=0.5 \\\n"
        "      --out runs/b.json\n"
        "  satfault bench fig3_proposed_sat_fault --set backend=compiled --set duration=0.5 \\\n"
        "      --no-scipy --out runs/b.json --force\n"
        "  satfault bench ideal --set simulator.accuracy=1e-5 --set duration=0.5 \\\n"
        "      --out runs/b.json --force",
    )
    bench.add_argument(
        "scenarios",
        nargs="*",
        metavar="SCENARIO",
        help="scenario files or bundled names (default: the quick benchmark, see above)",
    )
    bench.add_argument(
        "--full",
        action="store_true",
        help="the five paper scenarios at their own durations (tens of minutes)",
    )
    bench.add_argument(
        "--repeats",
        type=int,
        metavar="N",
        help="runs per side, the median is kept (default 3 for the quick benchmark, else 5)",
    )
    bench.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE", help="override a field"
    )
    bench.add_argument(
        "--no-scipy",
        action="store_true",
        help="time the Drake side only (no tight reference, no scipy ladder)",
    )
    from satfault_drake import bench as bench_module

    bench.add_argument(
        "--realtime",
        action="store_true",
        help="the two-process 1 kHz run over LCM in real time, a row per controller backend "
        "(30 s each; --set duration=S for shorter)",
    )
    bench.add_argument(
        "--arms",
        action="store_true",
        help="the cost against the arm's size: the proposed run of arms of 2, 3, 6 and 7 joints, "
        "on each of --backends",
    )
    bench.add_argument(
        "--backends",
        default=",".join(bench_module.ARM_BACKENDS),
        metavar="NAME,...",
        help="with --arms: the backends of its rows (default: %(default)s)",
    )
    bench.add_argument(
        "--arm",
        action="append",
        default=[],
        metavar="SCENARIO",
        help="with --arms: only this arm's scenario (repeatable; default: every arm's)",
    )
    bench.add_argument(
        "--out",
        metavar="FILE.json",
        help="the JSON report (default: a new timestamped file under runs/)",
    )
    bench.add_argument("--force", action="store_true", help="replace an existing --out file")
    bench.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    from satfault_drake import bench

    if args.full and args.scenarios:
        raise CliError("--full: not allowed with scenarios; it runs the five paper scenarios")
    if args.arms:
        return _bench_arms(args)
    if args.realtime:
        return _bench_realtime(args)
    quick = not args.scenarios and not args.full
    repeats = args.repeats
    if repeats is None:
        repeats = bench.QUICK_REPEATS if quick else bench.FULL_REPEATS
    if repeats < 1:
        raise CliError(f"--repeats: {repeats} is not allowed; at least 1")
    out = Path(args.out) if args.out else default_out_file("bench")
    if out.suffix != ".json":
        raise CliError(f"--out {out}: is not allowed; a .json file")
    refuse_existing([out], args.force)
    if args.scenarios:
        paths = list(args.scenarios)
    else:
        names = bench.QUICK_SCENARIOS if quick else bench.PAPER_SCENARIOS
        folder = paper_scenarios_dir(names)
        paths = [folder / f"{n}.yaml" for n in names]
    for k, f in enumerate(paths):
        found = scenario_file(f)
        if found is None:
            raise CliError(f"{f}: no such scenario file, nor a bundled one")
        paths[k] = found
    overrides = {**(bench.QUICK_OVERRIDES if quick else {}), **parse_set(args.set)}

    def progress(message: str) -> None:  # one line each: readable in a log as on a terminal
        print(f"satfault bench: {message}", file=sys.stderr, flush=True)

    report = bench.run_bench(
        paths,
        repeats=repeats,
        overrides=overrides,
        scipy=not args.no_scipy,
        progress=progress,
        variants=None if args.scenarios else bench.VARIANTS,
    )
    report["command"] = command_line(args)
    (target,) = refuse_existing([out], args.force)  # again: a file made while it ran is kept
    bench.write_report(report, target)
    print(bench.format_table(report))
    return EXIT_OK


def _bench_realtime(args: argparse.Namespace) -> int:
    """satfault bench --realtime: the two-process 1 kHz run per backend (device/bench.py)."""
    from satfault_drake import bench
    from satfault_drake.device import bench as realtime

    if args.scenarios or args.full or args.arms:
        raise CliError("--realtime: not allowed with scenarios, --full or --arms")
    out = Path(args.out) if args.out else default_out_file("bench-realtime")
    if out.suffix != ".json":
        raise CliError(f"--out {out}: is not allowed; a .json file")
    (target,) = refuse_existing([out], args.force)
    duration = float(parse_set(args.set).get("duration", realtime.REALTIME_DURATION))
    if not 0 < duration <= 600:
        raise CliError(f"--set duration={duration:g}: is not allowed; in (0, 600] s")

    def progress(message: str) -> None:
        print(f"satfault bench: {message}", file=sys.stderr, flush=True)

    rows = realtime.realtime_rows(duration=duration, progress=progress)
    report = {"realtime": rows, "targets": realtime.REALTIME_TARGETS,
              "machine": bench.machine(), "command": command_line(args)}  # fmt: skip
    write_outputs({target: json.dumps(report, indent=2) + "\n"}, args.force)
    print(realtime.format_realtime_table(rows))
    return EXIT_OK


def _bench_arms(args: argparse.Namespace) -> int:
    """satfault bench --arms: the cost against the arm's size (README, "Arms of 6 and 7
    joints"): n, w, cold build, µs per regressor call, and each arm's proposed run."""
    from satfault_drake import bench
    from satfault_drake.systems.compiled import NO_COMPILER, compiler

    if args.scenarios or args.full:
        raise CliError("--arms: not allowed with scenarios or --full; it runs its own arms")
    out = Path(args.out) if args.out else default_out_file("bench-arms")
    if out.suffix != ".json":
        raise CliError(f"--out {out}: is not allowed; a .json file")
    (target,) = refuse_existing([out], args.force)
    overrides = parse_set(args.set)

    def progress(message: str) -> None:
        print(f"satfault bench: {message}", file=sys.stderr, flush=True)

    backends = tuple(b for b in args.backends.split(",") if b)
    for name in backends:
        if name not in bench.ARM_BACKENDS:
            raise CliError(
                f"--backends: {name!r} is not allowed; one of {', '.join(bench.ARM_BACKENDS)}"
            )
    for name in args.arm:
        if name not in bench.ARM_SCENARIOS:
            raise CliError(
                f"--arm: {name!r} is not allowed; one of {', '.join(bench.ARM_SCENARIOS)}"
            )
    if "compiled" in backends and compiler() is None:
        print(f"satfault bench: the compiled rows are left out: {NO_COMPILER}", file=sys.stderr)
        backends = tuple(b for b in backends if b != "compiled")
    repeats = 1 if args.repeats is None else args.repeats
    if repeats < 1:
        raise CliError(f"--repeats: {repeats} is not allowed; at least 1")
    rows = bench.arm_cost_table(
        bundled_dir(),
        overrides=overrides,
        progress=progress,
        backends=backends,
        repeats=repeats,
        scenarios=tuple(args.arm) or bench.ARM_SCENARIOS,
    )
    report = {"arms": rows, "overrides": overrides, "machine": bench.machine(),
              "command": command_line(args)}  # fmt: skip
    write_outputs({target: json.dumps(report, indent=2) + "\n"}, args.force)
    print(bench.format_arm_cost_table(rows))
    return EXIT_OK
