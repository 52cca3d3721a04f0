"""``satfault run``: a scenario run, written as a run folder (log.npz, summary.json,
scenario.yaml).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from satfault_drake.cli.common import EXIT_OK, EXIT_STOPPED, CliError, default_out_dir, subparser
from satfault_drake.files import (
    BadInput,
    check_output_folder,
    one_line,
    parse_set,
    scenario_file,
    signals_as_interrupt,
)

if TYPE_CHECKING:
    from satfault_drake.simulate import RunResult


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault run`` (its options, its handler) to the subcommands ``sub``."""
    run = subparser(
        sub,
        "run",
        "run a scenario and write its log.npz, summary.json and scenario.yaml",
        "Runs a scenario YAML file and writes DIR/log.npz, DIR/summary.json and the "
        "resolved DIR/scenario.yaml (which reruns it exactly). Exit status: 0 completed, "
        "2 bad input, 3 stopped early.",
        "examples:\n"
        "  satfault run ideal --out runs/ideal --set duration=1\n"
        '  satfault run fig3_proposed_sat_fault --set "actuator.u_max[1]=10" --set duration=0.5 '
        "--quiet",
    )
    run.add_argument("scenario", help="a scenario file or a bundled scenario's name")
    run.add_argument(
        "--out",
        metavar="DIR",
        help="output folder (default: a new timestamped folder under runs/); an existing "
        "non-empty folder is refused unless --force",
    )
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a field by its dotted path, the value in YAML "
        "(repeatable), e.g. --set controller.gains.K_s=[6,6]",
    )
    run.add_argument("--force", action="store_true", help="replace a non-empty --out folder")
    run.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar; print only the run folder instead of the result line",
    )
    run.set_defaults(func=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    from satfault_drake.checks import pre_run_warnings
    from satfault_drake.diagram import build_diagram
    from satfault_drake.scenario import load_scenario
    from satfault_drake.simulate import run_simulation

    scenario = load_scenario(args.scenario, overrides=parse_set(args.set))
    out = Path(args.out) if args.out else default_out_dir(scenario.name)
    source = scenario_file(args.scenario)
    inputs = [source] if source else []
    check_output_folder(out, args.force, inputs=inputs)  # before the work (resolved)
    built = build_diagram(scenario)
    if built.robot.notes:
        print(f"satfault: note: {built.robot.notes}", file=sys.stderr)
    warnings = pre_run_warnings(scenario, built.robot)
    for warning in warnings:
        print(f"satfault: warning: {warning}", file=sys.stderr)
    show = not args.quiet and sys.stderr.isatty()
    with signals_as_interrupt():  # SIGTERM, SIGHUP: interrupted like Ctrl-C, the log kept
        result = run_simulation(scenario, progress=show, built=built, warnings=warnings)
    _write_run_folder(result, out, args.force, inputs)
    s = result.summary
    m = s["metrics"]
    if s["joint_limit_warning"]:
        print(f"satfault: warning: {s['joint_limit_warning']}", file=sys.stderr)
    if s["status"] != "completed":
        print(
            f"satfault: run {s['status']} at t = {s['t_end']:.4g} s: {s['reason']} "
            f"(log kept in {out})",
            file=sys.stderr,
        )
        return EXIT_STOPPED
    if args.quiet:
        print(out)  # only where the run is
    else:
        print(
            f"{scenario.name}: {s['status']}, t_end = {s['t_end']:g} s, wall {s['wall_s']:.2f} s "
            f"(build {s['build_s']:.3f} s); mean ‖e‖ over the last {m['tail_s']:g} s = "
            f"{m['mean_e_tail']:.3e} m; max |τ_applied| = "
            f"{', '.join(f'{x:.3g}' for x in m['max_abs_tau_applied'])} N·m -> {out}"
        )
    return EXIT_OK


def _write_run_folder(result: RunResult, out: Path, force: bool, inputs: list[Path]) -> Path:
    """write_run into ``out`` (checked again, in the command's words: another run may have
    written there while this one ran); returns the folder written, resolved."""
    from satfault_drake.simulate import write_run

    try:
        resolved = check_output_folder(out, force, inputs=inputs)
    except BadInput as e:  # it was allowed before the run: it changed while the run ran
        why = "it changed while this run ran; this run is not written"
        raise CliError(f"{one_line(e)} ({why})") from None
    try:
        write_run(result, resolved, force=force)
    except FileExistsError:  # filled in the instant between the check and the rename
        raise CliError(
            f"--out {one_line(out, 200)}: another run wrote there while this one ran; allowed: "
            "another --out, or --force to replace that run"
        ) from None
    return resolved
