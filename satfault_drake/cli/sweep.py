"""``satfault sweep``: scenarios over a grid or a random sample of fields."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from satfault_drake.cli.common import EXIT_OK, default_out_dir, set_option, subparser


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault sweep`` (its options, its handler) to the subcommands ``sub``."""
    sweep = subparser(
        sub,
        "sweep",
        "run scenarios over a grid or a random sample of fields; one table row per run",
        "Runs every scenario of a sweep file at every point of its grid (or random sample) "
        "of scenario fields and appends one row per run (inputs, status, metrics) to "
        "DIR/results.csv as it finishes; writes DIR/sweep.yaml and DIR/heatmap.png (with "
        "classify: a class per run, the fraction of each per scenario printed and in "
        "DIR/classes.csv, and DIR/boundary.png). Rerunning "
        "it on the same DIR runs only the points not yet done. Exit status: 0 every point "
        "done (whatever its run's status), 2 bad input, 3 interrupted.",
        "examples:\n"
        "  satfault sweep my_sweep.yaml --out runs/mine --workers 2\n"
        "  satfault sweep my_sweep.yaml --out runs/mine       (resumed: nothing left to run)\n"
        "  satfault sweep my_sweep.yaml --out runs/on_dask --scheduler tcp://127.0.0.1:8786",
    )
    sweep.add_argument("sweep_file", metavar="SWEEP.yaml", help="the sweep YAML file")
    sweep.add_argument(
        "--out",
        metavar="DIR",
        help="output folder (default: a new timestamped folder under runs/); a folder of the "
        "same sweep is resumed, one of another sweep refused unless --force",
    )
    where = sweep.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, metavar="N", help="local worker processes (default: every core)"
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on this Dask distributed scheduler instead: tcp://HOST:PORT, tls://HOST:PORT "
        "or HOST:PORT; it must answer within 10 s",
    )
    sweep.add_argument(
        "--force",
        action="store_true",
        help="start this sweep in a folder of another one (its results.csv is kept renamed)",
    )
    sweep.add_argument(
        "--samples",
        type=int,
        metavar="N",
        help="a random sweep's first N points only (a smaller version of the study: its "
        "points are the study's first N; give it its own --out)",
    )
    sweep.add_argument(
        "--quiet", action="store_true", help="no progress bar, no result line, no class table"
    )
    set_option(
        sweep,
        "every run, after the sweep file's own set: (kept in DIR/sweep.yaml; a resume with "
        "another --set is another sweep)",
    )
    sweep.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    from satfault_drake.sweep import load_sweep, run_sweep, summary_line

    sweep = load_sweep(args.sweep_file, samples=args.samples, extra_set=args.set)
    out = Path(args.out) if args.out else default_out_dir(sweep.config.name)
    show = not args.quiet and sys.stderr.isatty()
    result = run_sweep(
        sweep, out, workers=args.workers, scheduler=args.scheduler, force=args.force, progress=show
    )
    if not args.quiet:
        if result.classes is not None:
            from satfault_drake.sweep.montecarlo import CLASSES_CSV, summary_table

            print(summary_table(result.classes))
            print(f"(fractions of each scenario's classified runs -> {out / CLASSES_CSV})")
        print(summary_line(result))
    return EXIT_OK
