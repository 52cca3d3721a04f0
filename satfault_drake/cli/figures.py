"""``satfault figures``: the paper's Figs. 1-5 (or, with --touch, the simulated Figs. 6-7)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

from satfault_drake import files
from satfault_drake.cli.common import (
    EXIT_OK,
    CliError,
    paper_scenarios_dir,
    read_run,
    refuse_existing,
    subparser,
    warn_if_stopped,
    write_outputs,
)
from satfault_drake.files import check_output_folder, one_line, parse_set

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from satfault_drake.scenario import Scenario


# The paper's scenarios the figures come from: file stems in diagrams/ (= run folder names).
FIGURE_RUNS = {
    "law6": "fig1_law6_saturation",
    "proposed": "fig3_proposed_sat_fault",
    "ideal": "ideal",
}


FIGURE_FILES = tuple(f"fig{k}.png" for k in range(1, 6))


# The experiment of section 5 in simulation (`satfault figures --touch`): Figs. 6 and 7.
TOUCH_FIGURE_RUNS = {"fig6.png": "touch_law2_saturation", "fig7.png": "touch_proposed_sat_fault"}


def _png_writer(fig: Figure) -> Callable[[BinaryIO], None]:
    return lambda f: fig.savefig(f, format="png", dpi=120)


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
    targets = refuse_existing([out / name for name in TOUCH_FIGURE_RUNS], args.force)
    figures = {}
    for fig_name, run_name in TOUCH_FIGURE_RUNS.items():
        if args.from_dir is not None:
            run_dir = Path(args.from_dir) / run_name
            if not run_dir.is_dir():
                raise CliError(f"--from {args.from_dir}: no run folder {run_name}/")
            log, scenario, summary = read_run(run_dir)
            warn_if_stopped(run_name, summary)
        else:
            from satfault_drake.scenario import load_scenario
            from satfault_drake.simulate import run_simulation, write_run

            scenario = load_scenario(
                paper_scenarios_dir(TOUCH_FIGURE_RUNS.values()) / f"{run_name}.yaml",
                overrides=parse_set(args.set),
            )
            save = Path(args.save_runs) / run_name if args.save_runs else None
            if save is not None:
                save = check_output_folder(save, args.force, option="--save-runs")
            print(f"satfault: running {run_name} ({scenario.duration:g} s)...", file=sys.stderr)
            result = run_simulation(scenario, progress=sys.stderr.isatty())
            if result.summary["status"] == "interrupted":
                raise KeyboardInterrupt
            warn_if_stopped(run_name, result.summary)
            if save is not None:
                write_run(result, save, force=args.force)
            log = result.log
        number = fig_name[3]
        figures[fig_name] = fig_touch_experiment(
            log, scenario.actuator.u_max, f"Fig. {number} (simulated): {scenario_caption(scenario)}"
        )
    pngs = {t: _png_writer(figures[t.name]) for t in targets}
    write_outputs(pngs, args.force)
    for name in TOUCH_FIGURE_RUNS:
        print(out / name)
    return EXIT_OK


def _figures_folder(out: str) -> Path:
    """The figures' --out folder: a symlink is refused, as for a run (never written through)."""
    if files.resolve_output(out).is_symlink():
        raise CliError(f"--out {one_line(out, 200)}: is a symlink; allowed: a real folder")
    return Path(out)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault figures`` (its options, its handler) to the subcommands ``sub``."""
    figures = subparser(
        sub,
        "figures",
        "make the paper's Figs. 1-5 (running its scenarios, or from prepared runs)",
        "Writes fig1.png ... fig5.png: Figs. 1-2 from the bundled fig1_law6_saturation "
        "(law (6) under saturation), Figs. 3-4 from fig3_proposed_sat_fault (the proposed law "
        "under saturation and fault), Fig. 5 the error norms of those and of ideal. Without "
        "--from it runs the three 30 s scenarios first (law (6) takes about 70 s on an idle "
        "2-core machine, the others a few seconds).",
        "examples:\n"
        "  satfault figures --out figures --save-runs runs/paper --set duration=0.5\n"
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
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a field of every scenario it runs (repeatable), e.g. --set duration=2 "
        "for a quick look",
    )
    figures.add_argument(
        "--touch",
        action="store_true",
        help="make the simulated Figs. 6 and 7 of the experiment instead (fig6.png, fig7.png "
        "from diagrams/touch_law2_saturation.yaml and diagrams/touch_proposed_sat_fault.yaml)",
    )
    figures.set_defaults(func=cmd_figures)


def cmd_figures(args: argparse.Namespace) -> int:
    if args.from_dir is not None and args.set:
        raise CliError("--set: not allowed with --from; it changes the runs --from reads")
    if getattr(args, "touch", False):
        return _touch_figures(args)
    out = _figures_folder(args.out)
    targets = refuse_existing([out / name for name in FIGURE_FILES], args.force)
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
            log, scenario, summary = read_run(run_dir)
            warn_if_stopped(name, summary)
            runs[key] = (log, scenario)
    else:
        from satfault_drake.scenario import load_scenario
        from satfault_drake.simulate import run_simulation, write_run

        folder = paper_scenarios_dir(FIGURE_RUNS.values())
        overrides = parse_set(args.set)
        scenarios = {
            k: load_scenario(folder / f"{n}.yaml", overrides=overrides)
            for k, n in FIGURE_RUNS.items()
        }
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
            warn_if_stopped(scenario.name, result.summary)
            if save is not None:
                write_run(result, saves[scenario.name], force=args.force)
            runs[key] = (result.log, scenario)
    figures = _paper_figures(runs)
    write_outputs({t: _png_writer(figures[t.name]) for t in targets}, args.force)
    for name in FIGURE_FILES:
        print(out / name)
    return EXIT_OK
