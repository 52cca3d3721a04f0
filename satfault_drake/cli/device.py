"""``satfault device``: the arm's process of a scenario's closed loop over LCM.

Its options and its handler serve ``satfault control`` too (control.py): the two processes
are the two ends of one contract (satfault_drake/device/messages.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from satfault_drake.cli.common import EXIT_OK, EXIT_STOPPED, default_out_dir, subparser
from satfault_drake.files import check_output_folder, parse_set, scenario_file, signals_as_interrupt


def add_role(sub: argparse._SubParsersAction, role: str, what: str) -> None:
    """Adds one of the two processes, ``satfault device`` or ``satfault control``, to the
    subcommands ``sub``.

    Args:
        sub: the subcommands of the ``satfault`` parser.
        role: ``"device"`` or ``"control"``.
        what: its one-line help.
    """
    two = subparser(
        sub,
        role,
        what,
        "One of the two processes of a scenario's closed loop over LCM (the contract: "
        "satfault_drake/device/messages.py): `satfault device` holds the arm (plant, "
        "actuator, sensing, friction), publishes its status every servo period and applies "
        "the last command; `satfault control` runs the law's blocks on the statuses and "
        "publishes the commands. Start both with the same scenario and --lcm URL. Exit "
        "status: 0 completed, 2 bad input, 3 stopped (lost, interrupted).",
        "examples:\n"
        "  satfault device fig3_proposed_sat_fault_1khz --out runs/dev --set duration=1 &\n"
        "  satfault control fig3_proposed_sat_fault_1khz --out runs/ctl --set duration=1 \\\n"
        "      --set backend=fused\n"
        "  satfault device fig3_proposed_sat_fault_1khz --lockstep --out runs/dev_ls \\\n"
        "      --set duration=1 --lcm 'udpm://239.255.76.67:7668?ttl=0' &\n"
        "  satfault control fig3_proposed_sat_fault_1khz --lockstep --out runs/ctl_ls \\\n"
        "      --set duration=1 --set backend=fused --lcm 'udpm://239.255.76.67:7668?ttl=0'",
    )
    two.add_argument("scenario", help="a scenario file or a bundled scenario's name")
    two.add_argument(
        "--lcm",
        metavar="URL",
        help="the LCM URL of the scenario's device.bus (default: the scenario's, "
        "udpm://239.255.76.67:7667?ttl=0 unless it says otherwise)",
    )
    two.add_argument(
        "--lockstep",
        action="store_true",
        help="deterministic: the device waits for each status's command and applies it "
        "over that period (both processes must be given it)",
    )
    two.add_argument(
        "--out",
        metavar="DIR",
        help="output folder (default: a new timestamped folder under runs/); an existing "
        "non-empty folder is refused unless --force",
    )
    two.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a field by its dotted path (repeatable), e.g. "
        "--set device.faults.drop_fraction=0.05",
    )
    two.add_argument("--force", action="store_true", help="replace a previous --out folder")
    two.add_argument("--quiet", action="store_true", help="print only the run folder")
    two.set_defaults(func=cmd_device)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault device`` (its options, its handler) to the subcommands ``sub``."""
    add_role(sub, "device", "the device process: the scenario's arm over LCM, in real time")


def cmd_device(args: argparse.Namespace) -> int:
    """satfault device and satfault control: one of the two processes over LCM."""
    from satfault_drake.device import CONTROL_FILES, DEVICE_FILES, run_control, run_device
    from satfault_drake.device.link import check_two_process
    from satfault_drake.scenario import load_scenario

    role = args.command
    scenario = load_scenario(args.scenario, overrides=parse_set(args.set))
    check_two_process(scenario, args.lockstep)
    out = Path(args.out) if args.out else default_out_dir(f"{scenario.name}-{role}")
    source = scenario_file(args.scenario)
    allowed = DEVICE_FILES if role == "device" else CONTROL_FILES
    check_output_folder(out, args.force, allowed=allowed, inputs=[source] if source else [])
    run = run_device if role == "device" else run_control
    with signals_as_interrupt():  # SIGTERM, SIGHUP: stopped like Ctrl-C, the log kept
        result = run(scenario, lockstep=args.lockstep, lcm_url=args.lcm)
    folder, status = (result.folder, result.status) if role == "device" else result
    folder.write(out)
    s = folder.summary
    if status != "completed":
        print(
            f"satfault: {role} {status} at t = {s['t_end']:.4g} s: {s['reason']} (kept in {out})",
            file=sys.stderr,
        )
        return EXIT_STOPPED
    print(out if args.quiet else f"{scenario.name} ({role}): completed, t_end = "
          f"{s['t_end']:g} s, wall {s['wall_s']:.2f} s -> {out}")  # fmt: skip
    return EXIT_OK
