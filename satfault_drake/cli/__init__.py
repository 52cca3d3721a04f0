"""The ``satfault`` command.

    satfault run fig3_proposed_sat_fault --out runs/fig3      (a bundled scenario, or a file)
    satfault run ideal --set actuator.delta=0.2 --set duration=10
    satfault compare runs/a runs/b --atol 1e-9 --atol-signal V=1e-6
    satfault figures --out runs/figures       (or --from RUNS_DIR to re-plot prepared runs)
    satfault plot runs/fig3                   (a quick look: runs/fig3/quick_look.png)
    satfault diagram ideal --out runs/ideal.svg

Exit status: 0 for success (a completed run, equal logs), 1 for logs that differ (compare),
2 for bad input refused before anything was written, with one line ``satfault: error: ...``,
3 for a run that stopped early (diverged, failed, interrupted), with one line saying what and
when, or an estimate `identify` refuses (the log does not support it), with one line saying
why and what to try. Every output file is written to a temporary file and renamed into
place, so a failed command leaves no partial output.

Each command is one module of this package (run.py, compare.py, ...): its ``add_parser``
beside its handler ``cmd_*``; common.py holds what they share. COMMANDS below lists them in
the order ``satfault --help`` shows them.
"""

from __future__ import annotations

import argparse
import sys
import textwrap

from satfault_drake import files
from satfault_drake.cli import (
    animate,
    bench,
    compare,
    control,
    device,
    diagram,
    figures,
    golden,
    identify,
    init,
    listing,
    plot,
    run,
    sweep,
)
from satfault_drake.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_STOPPED,
    CliError,
    Parser,
    Stream,
    open_standard_fds,
    os_error_message,
)
from satfault_drake.files import BadInput, one_line

# The subcommands, in the order ``satfault --help`` lists them.
COMMANDS = (
    run,
    device,
    control,
    compare,
    figures,
    plot,
    diagram,
    animate,
    sweep,
    listing,
    golden,
    bench,
    identify,
    init,
)

__all__ = ["CliError", "COMMANDS", "main", "make_parser"]


def make_parser() -> argparse.ArgumentParser:
    """The ``satfault`` argument parser with its subcommands."""
    parser = Parser(
        prog="satfault",
        description=textwrap.fill(
            "Adaptive tracking control under actuator saturation and partial loss of "
            "effectiveness (Ngo & Liu, JDSMC 2024), simulated as Drake block diagrams.",
            width=88,
        ),
        epilog="examples:\n"
        "  satfault run fig3_proposed_sat_fault --out runs/fig3 --set duration=0.5\n"
        "  satfault run fig3_proposed_sat_fault --out runs/fig3_again --set duration=0.5\n"
        "  satfault plot runs/fig3\n"
        "  satfault compare runs/fig3 runs/fig3_again --atol 1e-9\n"
        "  satfault figures --out runs/figures --set duration=0.5\n"
        "  satfault diagram ideal --out runs/ideal.svg",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from satfault_drake import __version__

    parser.add_argument(
        "--version", action="version", version=f"satfault {__version__}", help="print the version"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Runs the ``satfault`` command line; returns the exit status.

    Its messages go to stdout and stderr as they are: closed, full, a broken pipe or an
    encoding without ``‖``, they cost the messages, never the work or the exit status.
    """
    open_standard_fds()
    stdout, stderr = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = Stream(stdout), Stream(stderr)
    try:
        return _main(argv)
    finally:
        sys.stdout, sys.stderr = stdout, stderr


def _main(argv: list[str] | None) -> int:
    try:
        args = make_parser().parse_args(argv)
        args.argv = list(sys.argv[1:] if argv is None else argv)  # as the user gave it
        return args.func(args)
    except SystemExit as e:  # --help, argparse's own exit, or one of Drake's checks
        if isinstance(e.code, int) or e.code is None:
            return e.code or 0
        print(f"satfault: error: {one_line(e.code)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except files.DrakeAssertionError as e:
        print(f"satfault: error: {one_line(e)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("satfault: interrupted", file=sys.stderr)
        return EXIT_STOPPED
    except OSError as e:  # FileExistsError from write_run, permissions, a full disk...
        print(f"satfault: error: {one_line(os_error_message(e))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BadInput as e:
        print(f"satfault: error: {one_line(e)}", file=sys.stderr)
        return EXIT_BAD_INPUT
