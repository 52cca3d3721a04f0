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
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import io
import json
import math
import os
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import IO, TYPE_CHECKING, BinaryIO, NoReturn

import numpy as np

from satfault_drake import files
from satfault_drake.files import (
    BadInput,
    bundled_dir,
    check_output_file,
    check_output_folder,
    one_line,
    parse_set,
    read_log,
    safe_name,
    scenario_file,
    signals_as_interrupt,
    write_all_atomic,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from satfault_drake.scenario import Scenario
    from satfault_drake.simulate import RunResult

EXIT_OK, EXIT_DIFFERENT, EXIT_BAD_INPUT, EXIT_STOPPED = 0, 1, 2, 3


def _default_out_dir(name: str) -> Path:
    """runs/STAMP-NAME: the name made one safe folder name first (files.safe_name), so a
    scenario's name never leads out of runs/."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{stamp}-{safe_name(name)}"
    out, k = base, 1
    while os.path.lexists(out):
        k += 1
        out = base.with_name(f"{base.name}-{k}")
    return out


def _default_out_file(name: str, suffix: str = ".json") -> Path:
    """A new timestamped file under runs/, for a command whose --out was not given."""
    folder = _default_out_dir(name)
    return folder.with_name(folder.name + suffix)


def cmd_run(args: argparse.Namespace) -> int:
    from satfault_drake.checks import pre_run_warnings
    from satfault_drake.diagram import build_diagram
    from satfault_drake.scenario import load_scenario
    from satfault_drake.simulate import run_simulation

    scenario = load_scenario(args.scenario, overrides=parse_set(args.set))
    out = Path(args.out) if args.out else _default_out_dir(scenario.name)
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


def cmd_device(args: argparse.Namespace) -> int:
    """satfault device and satfault control: one of the two processes over LCM."""
    from satfault_drake.device import CONTROL_FILES, DEVICE_FILES, run_control, run_device
    from satfault_drake.device.link import check_two_process
    from satfault_drake.scenario import load_scenario

    role = args.command
    scenario = load_scenario(args.scenario, overrides=parse_set(args.set))
    check_two_process(scenario, args.lockstep)
    out = Path(args.out) if args.out else _default_out_dir(f"{scenario.name}-{role}")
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


# --------------------------------------------------------------------------------------------
# Shared helpers of the tool commands.


# The backends `satfault golden --backend` checks with (satfault_drake/scenario.py BACKENDS;
# written out here so the parser is built without importing Drake).
GOLDEN_BACKENDS = ("symbolic", "python", "fused", "compiled", "fastest")


class CliError(BadInput):
    """Bad input to a command: reported as one line, exit status 2."""


class _UsageError(CliError):
    """A command line argparse refused."""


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


def _refuse_existing(
    paths: list[Path], force: bool, option: str = "--out", suffixes: tuple[str, ...] = ()
) -> list[Path]:
    """Output files checked before the work (files.check_output_file); returns them resolved.

    Each path is resolved (``..`` and links of its folders) before it is looked at, so the
    file checked is the file written.
    """
    resolved = [check_output_file(p, True, option, suffixes=suffixes) for p in paths]
    existing = [p for p, r in zip(paths, resolved, strict=True) if os.path.lexists(r)]
    if existing and not force:
        names = ", ".join(one_line(p, 200) for p in existing)
        verb = "exists" if len(existing) == 1 else "exist"
        raise CliError(f"{option}: {names} already {verb}; use --force to replace")
    return resolved


def _write_outputs(contents: dict[Path, files.Content], force: bool) -> None:
    """The output files written at once; without ``force`` a file made there while the
    command worked is kept, and named in the command's words."""
    try:
        write_all_atomic(contents, replace=force)
    except FileExistsError as e:
        raise CliError(
            f"--out: {one_line(e.filename, 200)} was made while this command ran; allowed: "
            "another --out, or --force to replace it (nothing was written)"
        ) from None


# The signals of the log format the figures draw.
PLOTTED_SIGNALS = (
    "t",
    "q",
    "x",
    "x_d",
    "e",
    "tau_cmd",
    "tau_applied",
    "xi",
    "theta_hat",
    "delta_hat",
    "V",
)


def _read_run(run_dir: Path) -> tuple[dict[str, np.ndarray], Scenario, dict | None]:
    """A run folder's log (with the plotted signals), resolved scenario and summary."""
    from satfault_drake.simulate import load_run

    run = load_run(run_dir, PLOTTED_SIGNALS)
    return run.log, run.scenario, run.summary


def _warn_if_stopped(name: str, summary: dict | None) -> None:
    if summary and summary.get("status", "completed") != "completed":
        print(
            f"satfault: warning: {name} {summary['status']} at t = {summary.get('t_end')} s "
            f"({summary.get('reason', '')}); its figures end there",
            file=sys.stderr,
        )


def _png_writer(fig: Figure) -> Callable[[BinaryIO], None]:
    return lambda f: fig.savefig(f, format="png", dpi=120)


# --------------------------------------------------------------------------------------------
# satfault compare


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


def cmd_list(args: argparse.Namespace) -> int:
    """satfault list: the bundled scenarios, then the sweeps, each with its description."""
    import yaml

    names = files.bundled_names()
    sweeps = [n for n in names if n.startswith("sweep_")]
    width = max(map(len, names), default=0)
    for title, group in (("scenarios", [n for n in names if n not in sweeps]), ("sweeps", sweeps)):
        print(f"{title}:")
        for name in group:
            data = yaml.safe_load((bundled_dir() / f"{name}.yaml").read_text(encoding="utf-8"))
            description = data.get("description", "") if isinstance(data, dict) else ""
            print(f"  {name:<{width}}  {one_line(description, 160)}")
    return EXIT_OK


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


# --------------------------------------------------------------------------------------------
# satfault figures

# The paper's scenarios the figures come from: file stems in diagrams/ (= run folder names).
FIGURE_RUNS = {
    "law6": "fig1_law6_saturation",
    "proposed": "fig3_proposed_sat_fault",
    "ideal": "ideal",
}
FIGURE_FILES = tuple(f"fig{k}.png" for k in range(1, 6))
# The experiment of section 5 in simulation (`satfault figures --touch`): Figs. 6 and 7.
TOUCH_FIGURE_RUNS = {"fig6.png": "touch_law2_saturation", "fig7.png": "touch_proposed_sat_fault"}


def paper_scenarios_dir(names: object = FIGURE_RUNS.values()) -> Path:
    """The folder of the bundled scenario files, checked to hold ``names`` (stems)."""
    folder = files.bundled_dir()
    if not folder.is_dir():
        raise CliError(
            f"the paper's scenario files are not found: {folder} does not exist (reinstall "
            "the package, or re-plot prepared runs with --from RUNS_DIR)"
        )
    missing = [f"{n}.yaml" for n in names if not (folder / f"{n}.yaml").is_file()]
    if missing:
        raise CliError(f"{folder}: missing scenario file(s) {', '.join(missing)}")
    return folder


def _paper_figures(
    runs: dict[str, tuple[dict[str, np.ndarray], Scenario]],
) -> dict[str, Figure]:
    from satfault_drake.plotting import (
        fig_error_norms,
        fig_torques,
        fig_tracking,
        scenario_caption,
    )

    (law6, s6), (prop, sp), (ideal, si) = runs["law6"], runs["proposed"], runs["ideal"]
    c6, cp, ci = scenario_caption(s6), scenario_caption(sp), scenario_caption(si)
    return {
        "fig1.png": fig_tracking(law6, f"Fig. 1: position tracking under {c6}"),
        "fig2.png": fig_torques(law6, s6.actuator.u_max, f"Fig. 2: actuator torques under {c6}"),
        "fig3.png": fig_tracking(prop, f"Fig. 3: position tracking under {cp}"),
        "fig4.png": fig_torques(prop, sp.actuator.u_max, f"Fig. 4: actuator torques under {cp}"),
        "fig5.png": fig_error_norms(
            {f"ideal actuators: {ci}": ideal, c6: law6, cp: prop},
            "Fig. 5: norms of the tracking errors",
        ),
    }


def _touch_figures(args: argparse.Namespace) -> int:
    """Figs. 6 and 7 from the Touch scenarios (run now, or read with --from)."""
    from satfault_drake.plotting import fig_touch_experiment, scenario_caption

    out = _figures_folder(args.out)
    targets = _refuse_existing([out / name for name in TOUCH_FIGURE_RUNS], args.force)
    figures = {}
    for fig_name, run_name in TOUCH_FIGURE_RUNS.items():
        if args.from_dir is not None:
            run_dir = Path(args.from_dir) / run_name
            if not run_dir.is_dir():
                raise CliError(f"--from {args.from_dir}: no run folder {run_name}/")
            log, scenario, summary = _read_run(run_dir)
            _warn_if_stopped(run_name, summary)
        else:
            from satfault_drake.scenario import load_scenario
            from satfault_drake.simulate import run_simulation, write_run

            scenario = load_scenario(
                paper_scenarios_dir(TOUCH_FIGURE_RUNS.values()) / f"{run_name}.yaml"
            )
            save = Path(args.save_runs) / run_name if args.save_runs else None
            if save is not None:
                save = check_output_folder(save, args.force, option="--save-runs")
            print(f"satfault: running {run_name} ({scenario.duration:g} s)...", file=sys.stderr)
            result = run_simulation(scenario, progress=sys.stderr.isatty())
            if result.summary["status"] == "interrupted":
                raise KeyboardInterrupt
            _warn_if_stopped(run_name, result.summary)
            if save is not None:
                write_run(result, save, force=args.force)
            log = result.log
        number = fig_name[3]
        figures[fig_name] = fig_touch_experiment(
            log, scenario.actuator.u_max, f"Fig. {number} (simulated): {scenario_caption(scenario)}"
        )
    pngs = {t: _png_writer(figures[t.name]) for t in targets}
    _write_outputs(pngs, args.force)
    for name in TOUCH_FIGURE_RUNS:
        print(out / name)
    return EXIT_OK


def _figures_folder(out: str) -> Path:
    """The figures' --out folder: a symlink is refused, as for a run (never written through)."""
    if files.resolve_output(out).is_symlink():
        raise CliError(f"--out {one_line(out, 200)}: is a symlink; allowed: a real folder")
    return Path(out)


def cmd_figures(args: argparse.Namespace) -> int:
    if getattr(args, "touch", False):
        return _touch_figures(args)
    out = _figures_folder(args.out)
    targets = _refuse_existing([out / name for name in FIGURE_FILES], args.force)
    runs: dict[str, tuple[dict[str, np.ndarray], Scenario]] = {}
    if args.from_dir is not None:
        root = Path(args.from_dir)
        if not root.is_dir():
            raise CliError(f"--from {root}: no such folder")
        for key, name in FIGURE_RUNS.items():
            run_dir = root / name
            if not run_dir.is_dir():
                raise CliError(
                    f"--from {root}: no run folder {name}/ (expected the runs "
                    f"{', '.join(FIGURE_RUNS.values())})"
                )
            log, scenario, summary = _read_run(run_dir)
            _warn_if_stopped(name, summary)
            runs[key] = (log, scenario)
    else:
        from satfault_drake.scenario import load_scenario
        from satfault_drake.simulate import run_simulation, write_run

        folder = paper_scenarios_dir()
        scenarios = {k: load_scenario(folder / f"{n}.yaml") for k, n in FIGURE_RUNS.items()}
        save = Path(args.save_runs) if args.save_runs else None
        saves = {}
        if save is not None:
            for name in FIGURE_RUNS.values():
                saves[name] = check_output_folder(save / name, args.force, option="--save-runs")
        for key, scenario in scenarios.items():
            print(
                f"satfault: running {scenario.name} ({scenario.duration:g} s simulated)...",
                file=sys.stderr,
            )
            result = run_simulation(scenario, progress=sys.stderr.isatty())
            if result.summary["status"] == "interrupted":
                raise KeyboardInterrupt  # run_simulation stops quietly; stop the command too
            _warn_if_stopped(scenario.name, result.summary)
            if save is not None:
                write_run(result, saves[scenario.name], force=args.force)
            runs[key] = (result.log, scenario)
    figures = _paper_figures(runs)
    _write_outputs({t: _png_writer(figures[t.name]) for t in targets}, args.force)
    for name in FIGURE_FILES:
        print(out / name)
    return EXIT_OK


# --------------------------------------------------------------------------------------------
# satfault plot

PLOT_FORMATS = ("png", "pdf", "svg")


def cmd_plot(args: argparse.Namespace) -> int:
    from satfault_drake.plotting import fig_quick_look

    given = Path(args.log_dir)
    run_dir = given.parent if given.is_file() and given.suffix == ".npz" else given
    out = Path(args.out) if args.out else run_dir / "quick_look.png"
    fmt = out.suffix.lstrip(".").lower()
    if fmt not in PLOT_FORMATS:
        raise CliError(f"--out {out}: unknown image type; allowed: .png, .pdf, .svg")
    (target,) = _refuse_existing([out], args.force)
    log, scenario, summary = _read_run(run_dir)
    _warn_if_stopped(str(run_dir), summary)
    try:
        fig = fig_quick_look(log, scenario)
    except (IndexError, ValueError) as e:  # columns that do not fit the scenario's arm
        raise CliError(
            f"{run_dir}: its log does not fit its scenario.yaml ({type(e).__name__}: "
            f"{one_line(e, 120)})"
        ) from None
    _write_outputs({target: lambda f: fig.savefig(f, format=fmt, dpi=120)}, args.force)
    print(out)
    return EXIT_OK


# --------------------------------------------------------------------------------------------
# satfault diagram


def cmd_diagram(args: argparse.Namespace) -> int:
    from satfault_drake.plotting import block_diagram_dot, dot_program, render_svg
    from satfault_drake.scenario import load_scenario

    out = Path(args.out)
    if out.suffix.lower() != ".svg":
        raise CliError(f"--out {out}: expected a file name ending in .svg")
    (target,) = _refuse_existing([out], args.force)
    scenario = load_scenario(args.scenario)  # the input first: a missing file is its error
    dot_program()  # then, before building anything, a missing graphviz
    svg = render_svg(block_diagram_dot(scenario))
    _write_outputs({target: lambda f: f.write(svg)}, args.force)
    print(out)
    return EXIT_OK


# --------------------------------------------------------------------------------------------
# satfault animate


def cmd_animate(args: argparse.Namespace) -> int:
    from satfault_drake.animate import animate_run

    out = Path(args.out) if args.out else Path(args.log_dir) / "animation.html"
    (target,) = _refuse_existing([out], args.force, suffixes=(".html", ".htm"))
    animate_run(args.log_dir, target, force=args.force)
    print(out)
    return EXIT_OK


# --------------------------------------------------------------------------------------------
# satfault sweep


def cmd_sweep(args: argparse.Namespace) -> int:
    from satfault_drake.sweep import load_sweep, run_sweep, summary_line

    sweep = load_sweep(args.sweep_file, samples=args.samples)
    out = Path(args.out) if args.out else _default_out_dir(sweep.config.name)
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


# --------------------------------------------------------------------------------------------
# satfault identify


def cmd_identify(args: argparse.Namespace) -> int:
    from satfault_drake.identify import IdentifyRefused, identify_run, write_json

    out = Path(args.out)
    if out.suffix != ".json":
        raise CliError(f"--out {out}: is not allowed; a .json file")
    (target,) = _refuse_existing([out], args.force)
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


# --------------------------------------------------------------------------------------------
# The parser.


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``satfault: error: ...``) raised, not printed."""

    def error(self, message: str) -> NoReturn:
        raise _UsageError(f"{message} (see '{self.prog} --help')")


def _subparser(
    sub: argparse._SubParsersAction, name: str, help_text: str, description: str, epilog: str
) -> argparse.ArgumentParser:
    return sub.add_parser(
        name,
        help=help_text,
        description=textwrap.fill(description, width=88),
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


_RUN_DIR_HELP = "a run folder (with log.npz and scenario.yaml)"


def _one_output(
    parser: argparse.ArgumentParser, metavar: str, what: str, *, required: bool = False
) -> None:
    """The --out and --force options of a command that writes one file."""
    parser.add_argument(
        "--out",
        metavar=metavar,
        required=required,
        help=f"{what}; an existing file is refused unless --force",
    )
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")


def make_parser() -> argparse.ArgumentParser:
    """The ``satfault`` argument parser with its subcommands."""
    parser = _Parser(
        prog="satfault",
        description=textwrap.fill(
            "Adaptive tracking control under actuator saturation and partial loss of "
            "effectiveness (Ngo & Liu, JDSMC 2024), simulated as Drake block diagrams.",
            width=88,
        ),
        epilog="examples:\n"
        "  satfault run fig3_proposed_sat_fault --out runs/fig3\n"
        "  satfault plot runs/fig3\n"
        "  satfault compare runs/fig3 runs/fig3_again --atol 1e-9\n"
        "  satfault figures --out runs/figures\n"
        "  satfault diagram diagrams/ideal.yaml --out diagrams/ideal.svg --force",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from satfault_drake import __version__

    parser.add_argument(
        "--version", action="version", version=f"satfault {__version__}", help="print the version"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = _subparser(
        sub,
        "run",
        "run a scenario and write its log.npz, summary.json and scenario.yaml",
        "Runs a scenario YAML file and writes DIR/log.npz, DIR/summary.json and the "
        "resolved DIR/scenario.yaml (which reruns it exactly). Exit status: 0 completed, "
        "2 bad input, 3 stopped early.",
        "examples:\n"
        "  satfault run ideal --out runs/ideal --set duration=10\n"
        '  satfault run fig3_proposed_sat_fault --set "actuator.u_max[1]=10" --quiet',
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

    for role, what in (
        ("device", "the device process: the scenario's arm over LCM, in real time"),
        ("control", "the controller process: the scenario's law over LCM, at the servo rate"),
    ):
        two = _subparser(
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
            "  satfault device fig3_proposed_sat_fault_1khz --out runs/dev --set duration=5 &\n"
            "  satfault control fig3_proposed_sat_fault_1khz --out runs/ctl --set duration=5\n"
            "  satfault device SCENARIO --lockstep --lcm 'udpm://239.255.76.67:7667?ttl=0'",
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

    compare = _subparser(
        sub,
        "compare",
        "compare two run logs signal by signal",
        "Compares the logs of two runs on the same time grid, signal by signal: prints each "
        "signal's largest deviation, where and when it occurs, and the worst signal. An "
        "element passes when |A - B| <= atol + rtol*|B| (B is the reference); inf and nan are "
        "equal only to the same value at the same place. Exit status: 0 equal within "
        "tolerance, 1 different, 2 bad input (missing log, different signals or time grids).",
        "examples:\n"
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

    figures = _subparser(
        sub,
        "figures",
        "make the paper's Figs. 1-5 (running its scenarios, or from prepared runs)",
        "Writes fig1.png ... fig5.png: Figs. 1-2 from the bundled fig1_law6_saturation "
        "(law (6) under saturation), Figs. 3-4 from fig3_proposed_sat_fault (the proposed law "
        "under saturation and fault), Fig. 5 the error norms of those and of ideal. Without "
        "--from it runs the three 30 s scenarios first (law (6) takes about 70 s on an idle "
        "2-core machine, the others a few seconds).",
        "examples:\n"
        "  satfault figures --out figures --save-runs runs/paper\n"
        "  satfault figures --from runs/paper --out figures --force",
    )
    figures.add_argument(
        "--out",
        metavar="DIR",
        default=str(Path("runs") / "figures"),
        help="output folder (default: runs/figures/, beside the runs); existing figures are "
        "refused unless --force",
    )
    source = figures.add_mutually_exclusive_group()
    source.add_argument(
        "--from",
        dest="from_dir",
        metavar="RUNS_DIR",
        help="re-plot the run folders RUNS_DIR/fig1_law6_saturation, "
        "RUNS_DIR/fig3_proposed_sat_fault and RUNS_DIR/ideal instead of running",
    )
    source.add_argument(
        "--save-runs",
        metavar="DIR",
        help="also keep the runs as DIR/<scenario>/ run folders, for a later --from DIR",
    )
    figures.add_argument(
        "--force", action="store_true", help="replace existing figures (and --save-runs folders)"
    )
    figures.add_argument(
        "--touch",
        action="store_true",
        help="make the simulated Figs. 6 and 7 of the experiment instead (fig6.png, fig7.png "
        "from diagrams/touch_law2_saturation.yaml and diagrams/touch_proposed_sat_fault.yaml)",
    )
    figures.set_defaults(func=cmd_figures)

    plot = _subparser(
        sub,
        "plot",
        "plot one run on one page (quick look)",
        "Draws every signal of one run on one page: tracking, torques with their limits, "
        "the filter state xi, the fault estimate against the true fault, the parameter "
        "estimate against the true parameters, V and the error norm.",
        "examples:\n"
        "  satfault plot runs/fig3\n"
        "  satfault plot runs/fig3 --out fig3_look.pdf --force",
    )
    plot.add_argument("log_dir", metavar="LOG_DIR", help=_RUN_DIR_HELP)
    _one_output(plot, "FILE", "the image, .png, .pdf or .svg (default: LOG_DIR/quick_look.png)")
    plot.set_defaults(func=cmd_plot)

    diagram = _subparser(
        sub,
        "diagram",
        "render the Drake block diagram of a scenario as SVG",
        "Builds the scenario's closed loop and renders Drake's Graphviz view of it (one level "
        "deep) to SVG with Graphviz's dot program. The same scenario gives a byte-identical "
        "SVG with the same Graphviz version.",
        "examples:\n"
        "  satfault diagram fig3_proposed_sat_fault --out runs/fig3.svg\n"
        "  satfault diagram diagrams/ideal.yaml --out diagrams/ideal.svg --force",
    )
    diagram.add_argument("scenario", help="a scenario file or a bundled scenario's name")
    _one_output(diagram, "FILE.svg", "the SVG file to write", required=True)
    diagram.set_defaults(func=cmd_diagram)

    animate = _subparser(
        sub,
        "animate",
        "replay a run in Meshcat and write it as a standalone HTML page",
        "Replays a run folder's log in Meshcat: the arm drawn from its URDF, the desired path "
        "as a line, the actual path traced as the arm moves, each joint coloured by how far "
        "into saturation its actuator is (|(1 - delta) tau_p| / u_max: green 0, red 1). Writes "
        "a self-contained HTML page (Meshcat's StaticHtml) that opens offline in a browser and "
        "plays the run in real time.",
        "examples:\n"
        "  satfault animate runs/fig3                  (writes runs/fig3/animation.html)\n"
        "  satfault animate runs/fig3 --out /tmp/fig3.html --force",
    )
    animate.add_argument("log_dir", metavar="LOG_DIR", help=_RUN_DIR_HELP)
    _one_output(animate, "FILE.html", "the page to write (default: LOG_DIR/animation.html)")
    animate.set_defaults(func=cmd_animate)

    sweep = _subparser(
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
        "  satfault sweep diagrams/sweep_fault_severity.yaml --out runs/severity\n"
        "  satfault sweep my_sweep.yaml --out runs/mine --workers 2\n"
        "  satfault sweep my_sweep.yaml --out runs/mine --scheduler tcp://10.0.0.5:8786",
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
    sweep.set_defaults(func=cmd_sweep)

    listing = _subparser(
        sub,
        "list",
        "list the bundled scenarios and sweeps, each with its description",
        "Lists the scenario and sweep files bundled with the package, by the name that every "
        "SCENARIO (and sweep) argument takes, each with its one-line description.",
        "examples:\n  satfault list",
    )
    listing.set_defaults(func=cmd_list)

    gold = _subparser(
        sub,
        "golden",
        "check the scenario files' runs against their golden logs, or regenerate them",
        "Reruns each scenario and compares its log, downsampled to 0.1 s, with the stored "
        "golden signal by signal, with the tolerances of satfault_drake/golden.py. Exit 1 when "
        "a run differs, 3 when a run stops early (diverged, failed, interrupted: nothing is "
        "compared, no golden written). --update rewrites the goldens and prints what changed: "
        "a deliberate act, never automatic.",
        "examples:\n  satfault golden ideal fig3_proposed_sat_fault\n  satfault golden --update\n"
        "  satfault golden --backend compiled",
    )
    gold.add_argument(
        "names",
        nargs="*",
        metavar="NAME",
        help="scenario names (default: every YAML file in --diagrams)",
    )
    gold.add_argument(
        "--update", action="store_true", help="rerun and rewrite the goldens, printing what changed"
    )
    gold.add_argument(
        "--diagrams",
        metavar="DIR",
        help="folder of the scenario files (default: the bundled ones)",
    )
    gold.add_argument(
        "--golden-dir",
        default=str(Path("tests") / "golden"),
        metavar="DIR",
        help="folder of the golden logs (default: tests/golden/ of the source checkout this "
        "runs in)",
    )
    gold.add_argument(
        "--backend",
        choices=GOLDEN_BACKENDS,
        help="check the runs on this backend instead of each scenario's own (a scenario that "
        "refuses it is listed, not run); the goldens themselves are made with their own",
    )
    gold.set_defaults(func=cmd_golden)

    bench = _subparser(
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
        "examples:\n  satfault bench\n"
        "  satfault bench --full --out runs/bench_full.json\n"
        "  satfault bench fig3_proposed_sat_fault --repeats 5 --out runs/b.json\n"
        "  satfault bench fig3_proposed_sat_fault --set backend=compiled --out runs/b.json\n"
        "  satfault bench ideal --set simulator.accuracy=1e-5 --out runs/b.json",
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
        "--monte-carlo",
        type=int,
        metavar="N",
        help="with --arms: also N random 10 s points of the iiwa 14's proposed run on the "
        "compiled backend, 2 worker processes, and the 1,000-point study projected from them",
    )
    bench.add_argument(
        "--out",
        metavar="FILE.json",
        help="the JSON report (default: a new timestamped file under runs/)",
    )
    bench.add_argument("--force", action="store_true", help="replace an existing --out file")
    bench.set_defaults(func=cmd_bench)

    from satfault_drake import identify as idf

    ident = _subparser(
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
        "  satfault run diagrams/touch_identify_excitation.yaml --out runs/touch_id\n"
        "  satfault identify runs/touch_id --out runs/touch_theta.json\n"
        "  satfault identify device_log.npz --scenario my_arm.yaml --velocity positions "
        "--out theta.json",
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
    _add_init(sub)
    return parser


def _add_init(sub: argparse._SubParsersAction) -> None:
    init = _subparser(
        sub,
        "init",
        "write a scenario for your own arm from its URDF (every size, gain and limit derived)",
        "Writes a commented scenario that runs as written: the sizes n, p, w from the URDF, "
        "theta_hat a stated fraction of the URDF's Θ, q0 the middle of the joints' ranges (or "
        "--q0), a desired path through X(q0) checked to be reachable and away from singular "
        "configurations and joint limits, u_max the URDF's effort limits, and the gains "
        "scaled to the arm's inertia by the rule each comment states "
        "(satfault_drake/init.py). Nothing is written when a check fails (exit status 2).",
        "examples:\n"
        "  satfault init --urdf my_arm.urdf --ee tool0 --out my_arm.yaml\n"
        "  satfault run my_arm.yaml\n"
        "  satfault init --urdf package://my_robot_description/urdf/panda.urdf --ee panda_hand \\\n"
        "      --package-path /opt/ros/share/my_robot_description \\\n"
        "      --lock panda_finger_joint1=0.02 --lock panda_finger_joint2=0.02 --out panda.yaml",
    )
    init.add_argument("--urdf", required=True, metavar="FILE_OR_PACKAGE_URI", help="the URDF")
    init.add_argument("--ee", required=True, metavar="FRAME", help="the end-effector frame")
    init.add_argument("--out", required=True, metavar="SCENARIO.yaml", help="the scenario file")
    init.add_argument("--force", action="store_true", help="replace an existing --out file")
    init.add_argument("--law", default="proposed", help="ideal, aux or proposed (default proposed)")
    init.add_argument("--base-link", default="", help="the free root link to weld to the world")
    init.add_argument(
        "--lock",
        action="append",
        default=[],
        metavar="JOINT=VALUE",
        help="weld a joint at a position [rad or m] (fingers, a mimic pair); repeatable",
    )
    init.add_argument(
        "--task-axes", metavar="AXES", help="world axes of the task, e.g. 0,1,2 or xz"
    )
    init.add_argument("--q0", metavar="Q1,Q2,...", help="the start pose [rad or m]")
    init.add_argument(
        "--package-path",
        action="append",
        default=[],
        metavar="FOLDER",
        help="a ROS package folder the URDF's package:// URIs use; repeatable",
    )
    init.add_argument(
        "--theta-fraction",
        type=float,
        default=0.8,
        metavar="F",
        help="theta_hat(0) as this fraction of the URDF's Θ (default 0.8)",
    )
    init.set_defaults(func=cmd_init)


def _numbers(option: str, text: str) -> list[float]:
    try:
        values = [float(x) for x in text.replace(",", " ").split()]
    except ValueError:
        raise CliError(f"{option}: {text!r} is not allowed; numbers separated by commas") from None
    if not values or not all(math.isfinite(x) for x in values):
        raise CliError(f"{option}: {text!r} is not allowed; finite numbers separated by commas")
    return values


def cmd_init(args: argparse.Namespace) -> int:
    from satfault_drake.init import InitRequest, init_scenario

    locks: dict[str, float] = {}
    for item in args.lock:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise CliError(f"--lock: {item!r} is not allowed; JOINT=VALUE")
        locks[name.strip()] = _numbers("--lock", value)[0]
    axes = None
    if args.task_axes is not None:
        text = args.task_axes.strip().lower()
        if text and set(text) <= set("xyz"):
            axes = ["xyz".index(c) for c in text]
        else:
            axes = [int(x) for x in _numbers("--task-axes", text)]
    request = InitRequest(
        urdf=args.urdf,
        end_effector_frame=args.ee,
        law=args.law,
        base_link=args.base_link,
        lock_joints=locks,
        task_axes=axes,
        q0=_numbers("--q0", args.q0) if args.q0 is not None else None,
        package_paths=[str(Path(p).resolve()) for p in args.package_path],
        theta_fraction=args.theta_fraction,
    )
    path, scenario, plan = init_scenario(request, Path(args.out), force=args.force)
    n, p = len(scenario.initial.q), len(scenario.robot.task_axes)
    print(
        f"{path}: {scenario.name}, n = {n} joints, p = {p} task axes, w = "
        f"{len(scenario.initial.theta_hat)} parameters; path amplitude {plan.amplitude} m, "
        f"cond J <= {plan.worst_condition:.3g} along it. Run it: satfault run {path}"
    )
    return EXIT_OK


def cmd_bench(args: argparse.Namespace) -> int:
    from satfault_drake import bench

    if args.full and args.scenarios:
        raise CliError("--full: not allowed with scenarios; it runs the five paper scenarios")
    if args.arms:
        return _bench_arms(args)
    if args.monte_carlo is not None:
        raise CliError("--monte-carlo: allowed with --arms only")
    if args.realtime:
        return _bench_realtime(args)
    quick = not args.scenarios and not args.full
    repeats = args.repeats
    if repeats is None:
        repeats = bench.QUICK_REPEATS if quick else bench.FULL_REPEATS
    if repeats < 1:
        raise CliError(f"--repeats: {repeats} is not allowed; at least 1")
    out = Path(args.out) if args.out else _default_out_file("bench")
    if out.suffix != ".json":
        raise CliError(f"--out {out}: is not allowed; a .json file")
    _refuse_existing([out], args.force)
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
    report["command"] = _command_line(args)
    (target,) = _refuse_existing([out], args.force)  # again: a file made while it ran is kept
    bench.write_report(report, target)
    print(bench.format_table(report))
    return EXIT_OK


def _bench_realtime(args: argparse.Namespace) -> int:
    """satfault bench --realtime: the two-process 1 kHz run per backend (device/bench.py)."""
    from satfault_drake import bench
    from satfault_drake.device import bench as realtime

    if args.scenarios or args.full or args.arms:
        raise CliError("--realtime: not allowed with scenarios, --full or --arms")
    out = Path(args.out) if args.out else _default_out_file("bench-realtime")
    if out.suffix != ".json":
        raise CliError(f"--out {out}: is not allowed; a .json file")
    (target,) = _refuse_existing([out], args.force)
    duration = float(parse_set(args.set).get("duration", realtime.REALTIME_DURATION))
    if not 0 < duration <= 600:
        raise CliError(f"--set duration={duration:g}: is not allowed; in (0, 600] s")

    def progress(message: str) -> None:
        print(f"satfault bench: {message}", file=sys.stderr, flush=True)

    rows = realtime.realtime_rows(duration=duration, progress=progress)
    report = {"realtime": rows, "targets": realtime.REALTIME_TARGETS,
              "machine": bench.machine(), "command": _command_line(args)}  # fmt: skip
    _write_outputs({target: json.dumps(report, indent=2) + "\n"}, args.force)
    print(realtime.format_realtime_table(rows))
    return EXIT_OK


def _bench_arms(args: argparse.Namespace) -> int:
    """satfault bench --arms: the cost against the arm's size (README, "Arms of 6 and 7
    joints"): n, w, cold build, µs per regressor call, and each arm's proposed run."""
    from satfault_drake import bench
    from satfault_drake.systems.compiled import NO_COMPILER, compiler

    if args.scenarios or args.full:
        raise CliError("--arms: not allowed with scenarios or --full; it runs its own arms")
    out = Path(args.out) if args.out else _default_out_file("bench-arms")
    if out.suffix != ".json":
        raise CliError(f"--out {out}: is not allowed; a .json file")
    (target,) = _refuse_existing([out], args.force)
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
    monte_carlo = args.monte_carlo
    if monte_carlo is not None and monte_carlo < 1:
        raise CliError(f"--monte-carlo: {monte_carlo} is not allowed; at least 1 point")
    if monte_carlo is not None and compiler() is None:
        raise CliError(
            "--monte-carlo: not allowed without a C compiler (cc, gcc or clang on the PATH, "
            "or $CC): its points run compiled"
        )
    rows = bench.arm_cost_table(
        bundled_dir(),
        overrides=overrides,
        progress=progress,
        backends=backends,
        repeats=repeats,
        scenarios=tuple(args.arm) or bench.ARM_SCENARIOS,
    )
    report = {"arms": rows, "overrides": overrides, "machine": bench.machine(),
              "command": _command_line(args)}  # fmt: skip
    if monte_carlo is not None:
        progress(f"{bench.MONTE_CARLO_SCENARIO}: {monte_carlo} Monte Carlo points")
        report["monte_carlo"] = bench.monte_carlo_row(bundled_dir(), count=monte_carlo)
    _write_outputs({target: json.dumps(report, indent=2) + "\n"}, args.force)
    print(bench.format_arm_cost_table(rows))
    if monte_carlo is not None:
        print(bench.format_monte_carlo_row(report["monte_carlo"]))
    return EXIT_OK


def _command_line(args: argparse.Namespace) -> str:
    """The command as the user gave it, for a report that says how it was made."""
    import shlex

    return shlex.join(["satfault", *getattr(args, "argv", ())])


def cmd_golden(args: argparse.Namespace) -> int:
    from satfault_drake import golden
    from satfault_drake.diagram import build_diagram
    from satfault_drake.scenario import ScenarioError, load_scenario
    from satfault_drake.simulate import run_simulation

    diagrams = Path(args.diagrams) if args.diagrams else files.bundled_dir()
    golden_dir = files.resolve_output(args.golden_dir, "--golden-dir")
    if golden_dir.is_dir():  # an existing folder the user names, a link to one followed once
        golden_dir = Path(os.path.realpath(golden_dir))
    if not golden_dir.is_dir():
        raise CliError(
            f"--golden-dir {golden_dir}: no such folder; satfault golden needs a source "
            "checkout: run it in the repository's root (where tests/golden/ is), or give "
            "--golden-dir DIR"
        )
    names = args.names or golden.scenario_names(diagrams)
    for name in names:
        if not files.is_plain_name(name):
            raise CliError(
                f"{one_line(files.excerpt(name), 200)}: not a scenario name; allowed: the stem "
                "of a file in --diagrams (one name: no folder, no '..')"
            )
        if not (diagrams / f"{name}.yaml").is_file():
            raise CliError(f"{name}: no scenario {diagrams / (name + '.yaml')}")
    if args.update and args.backend:
        raise CliError(
            "--backend: only for checking; --update makes the goldens with each scenario's own "
            "backend"
        )
    if args.update:
        try:
            golden.update_goldens(names, diagrams, golden_dir)
        except golden.GoldenRunStoppedError as e:
            print(f"satfault: golden {e}; its golden is not written", file=sys.stderr)
            return EXIT_STOPPED
        print(f"goldens in {golden_dir}: {golden.total_size(golden_dir) / 1e3:.0f} kB in all")
        return EXIT_OK
    failed = []
    for name in names:
        if not golden.golden_path(name, golden_dir).is_file():
            raise CliError(
                f"{name}: no golden {golden.golden_path(name, golden_dir)}; "
                "make it with satfault golden --update"
            )
        over = {"backend": args.backend} if args.backend else {}
        scenario = load_scenario(diagrams / f"{name}.yaml", overrides=over)
        try:
            built = build_diagram(scenario)
        except ScenarioError as e:
            if not args.backend:
                raise
            print(f"{name}: not run on backend {args.backend}: {e}")  # (the arm refuses it)
            continue
        result = run_simulation(scenario, built=built)
        if result.summary["status"] != "completed":  # (a golden is of a completed run)
            stop = golden.GoldenRunStoppedError(name, result.summary)
            print(f"satfault: golden {stop}; not checked", file=sys.stderr)
            return EXIT_STOPPED
        passed, report = golden.check_golden(name, result.log, golden.load_golden(name, golden_dir))
        on = f" (backend {args.backend})" if args.backend else ""
        print(f"{name}: {'matches its golden' if passed else 'DIFFERS from its golden'}{on}")
        if not passed:
            print(report)
            failed.append(name)
    return 1 if failed else EXIT_OK


def _os_error_message(e: OSError) -> str:
    if e.strerror and e.filename:
        return f"{e.filename}: {e.strerror}"
    return str(e)


class _Stream(io.TextIOBase):
    """A standard stream that cannot fail the command: text its encoding cannot hold is
    written with backslash escapes, and a stream that is closed, full or a broken pipe
    drops what is written to it from then on (the command's work and its exit status do
    not depend on its messages)."""

    def __init__(self, stream: IO[str] | None) -> None:
        self._stream = stream

    @property
    def encoding(self) -> str:  # type: ignore[override]  # (TextIOBase's is a plain attribute)
        return getattr(self._stream, "encoding", None) or "utf-8"

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        stream = self._stream
        if stream is not None:
            try:
                try:
                    stream.write(text)
                except UnicodeEncodeError:
                    code = self.encoding
                    stream.write(text.encode(code, "backslashreplace").decode(code, "replace"))
                stream.flush()
            except (OSError, ValueError):  # (ValueError: a closed file)
                self._drop()
        return len(text)

    def flush(self) -> None:
        if self._stream is not None:
            try:
                self._stream.flush()
            except (OSError, ValueError):
                self._drop()

    def isatty(self) -> bool:
        try:
            return self._stream is not None and self._stream.isatty()
        except (OSError, ValueError):
            return False

    def fileno(self) -> int:
        if self._stream is None:
            raise OSError("the stream is closed")
        return self._stream.fileno()

    def _drop(self) -> None:
        """Stops writing; the process's own stream is pointed at the null device, so that
        what its buffer still holds goes there when Python flushes it at exit."""
        stream, self._stream = self._stream, None
        if stream is sys.__stdout__ or stream is sys.__stderr__:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                null = os.open(os.devnull, os.O_WRONLY)
                os.dup2(null, stream.fileno())  # type: ignore[union-attr]
                os.close(null)


def _open_standard_fds() -> None:
    """Opens the null device on a standard descriptor (0, 1, 2) that is closed, so that no
    file the command opens takes its number (and a library's writes to stderr with it)."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            null = os.open(os.devnull, os.O_RDWR)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)


def main(argv: list[str] | None = None) -> int:
    """Runs the ``satfault`` command line; returns the exit status.

    Its messages go to stdout and stderr as they are: closed, full, a broken pipe or an
    encoding without ``‖``, they cost the messages, never the work or the exit status.
    """
    _open_standard_fds()
    stdout, stderr = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _Stream(stdout), _Stream(stderr)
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
        print(f"satfault: error: {one_line(_os_error_message(e))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BadInput as e:
        print(f"satfault: error: {one_line(e)}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
