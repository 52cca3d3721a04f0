"""``satfault animate``: a run replayed in Meshcat, written as a standalone HTML page."""

from __future__ import annotations

import argparse
from pathlib import Path

from satfault_drake.cli.common import EXIT_OK, RUN_DIR_HELP, one_output, refuse_existing, subparser


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault animate`` (its options, its handler) to the subcommands ``sub``."""
    animate = subparser(
        sub,
        "animate",
        "replay a run in Meshcat and write it as a standalone HTML page",
        "Replays a run folder's log in Meshcat: the arm drawn from its URDF, the desired path "
        "as a line, the actual path traced as the arm moves, each joint coloured by how far "
        "into saturation its actuator is (|(1 - delta) tau_p| / u_max: green 0, red 1). Writes "
        "a self-contained HTML page (Meshcat's StaticHtml) that opens offline in a browser and "
        "plays the run in real time.",
        "examples:\n"
        "  satfault run fig3_proposed_sat_fault --out runs/fig3 --set duration=1\n"
        "  satfault animate runs/fig3                  (writes runs/fig3/animation.html)\n"
        "  satfault animate runs/fig3 --out fig3.html --force",
    )
    animate.add_argument("log_dir", metavar="LOG_DIR", help=RUN_DIR_HELP)
    one_output(animate, "FILE.html", "the page to write (default: LOG_DIR/animation.html)")
    animate.set_defaults(func=cmd_animate)


def cmd_animate(args: argparse.Namespace) -> int:
    from satfault_drake.animate import animate_run

    out = Path(args.out) if args.out else Path(args.log_dir) / "animation.html"
    (target,) = refuse_existing([out], args.force, suffixes=(".html", ".htm"))
    animate_run(args.log_dir, target, force=args.force)
    print(out)
    return EXIT_OK
