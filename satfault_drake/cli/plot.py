"""``satfault plot``: one run on one page (the quick look)."""

from __future__ import annotations

import argparse
from pathlib import Path

from satfault_drake.cli.common import (
    EXIT_OK,
    RUN_DIR_HELP,
    CliError,
    one_output,
    read_run,
    refuse_existing,
    subparser,
    warn_if_stopped,
    write_outputs,
)
from satfault_drake.files import one_line

PLOT_FORMATS = ("png", "pdf", "svg")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault plot`` (its options, its handler) to the subcommands ``sub``."""
    plot = subparser(
        sub,
        "plot",
        "plot one run on one page (quick look)",
        "Draws every signal of one run on one page: tracking, torques with their limits, "
        "the filter state xi, the fault estimate against the true fault, the parameter "
        "estimate against the true parameters, V and the error norm.",
        "examples:\n"
        "  satfault run fig3_proposed_sat_fault --out runs/fig3 --set duration=1\n"
        "  satfault plot runs/fig3                    (writes runs/fig3/quick_look.png)\n"
        "  satfault plot runs/fig3 --out fig3_look.pdf --force",
    )
    plot.add_argument("log_dir", metavar="LOG_DIR", help=RUN_DIR_HELP)
    one_output(plot, "FILE", "the image, .png, .pdf or .svg (default: LOG_DIR/quick_look.png)")
    plot.set_defaults(func=cmd_plot)


def cmd_plot(args: argparse.Namespace) -> int:
    from satfault_drake.plotting import fig_quick_look

    given = Path(args.log_dir)
    run_dir = given.parent if given.is_file() and given.suffix == ".npz" else given
    out = Path(args.out) if args.out else run_dir / "quick_look.png"
    fmt = out.suffix.lstrip(".").lower()
    if fmt not in PLOT_FORMATS:
        raise CliError(f"--out {out}: unknown image type; allowed: .png, .pdf, .svg")
    (target,) = refuse_existing([out], args.force)
    log, scenario, summary = read_run(run_dir)
    warn_if_stopped(str(run_dir), summary)
    try:
        fig = fig_quick_look(log, scenario)
    except (IndexError, ValueError) as e:  # columns that do not fit the scenario's arm
        raise CliError(
            f"{run_dir}: its log does not fit its scenario.yaml ({type(e).__name__}: "
            f"{one_line(e, 120)})"
        ) from None
    write_outputs({target: lambda f: fig.savefig(f, format=fmt, dpi=120)}, args.force)
    print(out)
    return EXIT_OK
