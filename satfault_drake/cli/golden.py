"""``satfault golden``: the scenario files' runs checked against their golden logs."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from satfault_drake import files
from satfault_drake.cli.common import EXIT_OK, EXIT_STOPPED, CliError, set_option, subparser
from satfault_drake.files import one_line, parse_set

# The backends `satfault golden --backend` checks with (the names of the backends' table,
# satfault_drake/systems/backends.py BACKENDS, in its order; written out here so the parser
# is built without importing Drake, and kept equal to it by tests/test_newcomer.py).
GOLDEN_BACKENDS = ("symbolic", "python", "fused", "compiled", "fastest")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault golden`` (its options, its handler) to the subcommands ``sub``."""
    gold = subparser(
        sub,
        "golden",
        "check the scenario files' runs against their golden logs, or regenerate them",
        "Reruns each scenario and compares its log, downsampled to 0.1 s, with the stored "
        "golden signal by signal, with the tolerances of satfault_drake/golden.py. Exit 1 when "
        "a run differs, 3 when a run stops early (diverged, failed, interrupted: nothing is "
        "compared, no golden written). --update rewrites the goldens and prints what changed: "
        "a deliberate act, never automatic.",
        "examples:\n  satfault golden ideal --backend compiled\n"
        "  satfault golden ideal --set duration=1\n"
        "  satfault golden --update ideal",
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
    set_option(
        gold,
        "every scenario it runs: a shorter run is checked against its golden's first samples; "
        "with --update the goldens written are of the changed runs",
    )
    gold.set_defaults(func=cmd_golden)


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
    overrides = parse_set(args.set)
    if args.update:
        try:
            golden.update_goldens(names, diagrams, golden_dir, overrides=overrides)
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
        over = {**overrides, **({"backend": args.backend} if args.backend else {})}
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
        reference = golden.load_golden(name, golden_dir)
        if overrides:  # a shorter run: the golden's samples over its time
            kept = len(golden.downsample(result.log)["t"])
            reference = {k: v[:kept] for k, v in reference.items()}
        passed, report = golden.check_golden(name, result.log, reference)
        on = f" (backend {args.backend})" if args.backend else ""
        print(f"{name}: {'matches its golden' if passed else 'DIFFERS from its golden'}{on}")
        if not passed:
            print(report)
            failed.append(name)
    return 1 if failed else EXIT_OK
