"""``satfault identify``: the arm's parameters estimated from a run's log."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from satfault_drake.cli.common import EXIT_OK, EXIT_STOPPED, CliError, refuse_existing, subparser
from satfault_drake.files import one_line


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault identify`` (its options, its handler) to the subcommands ``sub``."""
    from satfault_drake import identify as idf

    ident = subparser(
        sub,
        "identify",
        "estimate the arm's parameters Θ from a run's log (least squares, with 95 %% intervals)",
        "Estimates Θ, in the order of the scenario's regressor, by least squares from the "
        "log's q, q̇ (or its estimate) and τ_applied, without q̈: the filtered momentum "
        "λ/(s+λ)[ṗ − Cᵀq̇ + G] = λ/(s+λ)τ (default) or the energy balance over windows "
        "(satfault_drake/identify.py). Writes theta, theta_std, the 95 % intervals, the "
        "condition number of the scaled data and the URDF's theta_true as JSON. The stretches "
        "the log cannot resolve (a transient faster than its period, a filtered v, a "
        "saturated torque) are left out and listed (--exclude none keeps them). A log that "
        "does not excite every parameter is refused (exit status 2), and so is a fit that "
        "does not explain the data (relative residual above --max-residual, exit status 3); "
        "nothing is written then.",
        "examples:\n"
        "  satfault run touch_identify_excitation --out runs/touch_id --set duration=5\n"
        "  satfault identify runs/touch_id --out runs/touch_theta.json\n"
        "  satfault identify runs/touch_id/log.npz --scenario runs/touch_id/scenario.yaml "
        "--velocity positions --out theta.json",
    )
    ident.add_argument("run_dir", metavar="RUN_DIR", help="a run folder (or a log.npz file)")
    ident.add_argument("--out", required=True, metavar="FILE.json", help="the JSON result")
    ident.add_argument("--force", action="store_true", help="replace an existing --out file")
    ident.add_argument(
        "--scenario",
        metavar="FILE.yaml",
        help="the arm's scenario (default: RUN_DIR/scenario.yaml); needed for a bare log file",
    )
    ident.add_argument(
        "--method", default="momentum", choices=idf.METHODS, help="the form (default momentum)"
    )
    ident.add_argument(
        "--window",
        type=float,
        default=idf.DEFAULT_WINDOW,
        metavar="SECONDS",
        help=f"window of the energy form (default {idf.DEFAULT_WINDOW:g} s; from 2 log periods to "
        "the log's length)",
    )
    ident.add_argument(
        "--lambda",
        dest="lam",
        type=float,
        default=idf.DEFAULT_LAMBDA,
        metavar="PER_SECOND",
        help=f"λ of the momentum form's filter λ/(s+λ) (default {idf.DEFAULT_LAMBDA:g} /s; from "
        "3/(log length) to 1/(log period))",
    )
    ident.add_argument(
        "--velocity",
        default="log",
        choices=idf.VELOCITY_SOURCES,
        help="q̇: the log's v (default), or a zero-phase fit of the logged q (for a device's "
        "quantized encoders)",
    )
    ident.add_argument(
        "--smooth",
        type=float,
        default=idf.DEFAULT_SMOOTH,
        metavar="SECONDS",
        help=f"half-width of that fit (default {idf.DEFAULT_SMOOTH:g} s; at most half the log's "
        "length)",
    )
    ident.add_argument(
        "--torque-sample",
        default="auto",
        choices=idf.TORQUE_SAMPLES,
        help="τ between samples: smooth (trapezoid) or held, logged at the end or the start of "
        "its interval (default auto: held at the end for a controller sampled at the log period)",
    )
    ident.add_argument(
        "--start",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="use the log from this time on (skip a start-up transient; default 0)",
    )
    ident.add_argument(
        "--exclude",
        default="auto",
        choices=idf.EXCLUDE_MODES,
        help="auto (default): leave out the stretches the log does not resolve (q and v "
        "disagree between samples, τ faster than the log period, τ at its limit); none: "
        "keep every sample",
    )
    ident.add_argument(
        "--max-residual",
        type=float,
        default=idf.MAX_RESIDUAL,
        metavar="FRACTION",
        help=f"refuse a fit whose relative residual ‖ΦΘ−y‖/‖y‖ is larger (default "
        f"{idf.MAX_RESIDUAL:g})",
    )
    ident.add_argument(
        "--max-condition",
        type=float,
        default=idf.MAX_CONDITION,
        metavar="X",
        help=f"refuse a log whose scaled data matrix has a larger condition number "
        f"(default {idf.MAX_CONDITION:g})",
    )
    ident.set_defaults(func=cmd_identify)


def cmd_identify(args: argparse.Namespace) -> int:
    from satfault_drake.identify import IdentifyRefused, identify_run, write_json

    out = Path(args.out)
    if out.suffix != ".json":
        raise CliError(f"--out {out}: is not allowed; a .json file")
    (target,) = refuse_existing([out], args.force)
    try:
        result = identify_run(
            args.run_dir,
            args.scenario,
            method=args.method,
            window=args.window,
            lam=args.lam,
            velocity=args.velocity,
            smooth=args.smooth,
            torque_sample=args.torque_sample,
            start=args.start,
            exclude=args.exclude,
            max_condition=args.max_condition,
            max_residual=args.max_residual,
        )
    except IdentifyRefused as e:  # the log does not support an estimate: nothing written
        print(f"satfault: error: {one_line(e)}", file=sys.stderr)
        return EXIT_STOPPED
    write_json(result, target, force=args.force)
    excluded = result.info["excluded"]
    note = ""
    if excluded:
        spans = ", ".join(f"{s['t_from']:.3g}-{s['t_to']:.3g} s" for s in excluded[:3])
        more = f" and {len(excluded) - 3} more" if len(excluded) > 3 else ""
        reasons = list(dict.fromkeys(r for s in excluded for r in s["reasons"]))
        note = (
            f"; excluded {spans}{more} ({result.info['excluded_fraction']:.1%} of the log: "
            f"{'; '.join(reasons)})"
        )
    print(
        f"{args.run_dir}: {result.method} form, {result.rows} rows, condition "
        f"{result.condition:.3g}, residual RMS {result.residual_rms:.3g} "
        f"({result.info['residual_relative']:.2g} of the data){note} -> {out}"
    )
    return EXIT_OK
