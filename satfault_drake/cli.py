"""The ``satfault`` command.

    satfault run diagrams/fig3_proposed_sat_fault.yaml --out runs/fig3
    satfault run diagrams/ideal.yaml --set actuator.u_max=[20,20] --set duration=10

Exit status: 0 for a completed run, 2 for a scenario refused before anything ran, 3 for a run
that stopped early (diverged, failed, interrupted), with one line saying what and when.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
from pathlib import Path

import yaml

from satfault_drake.scenario import ScenarioError

EXIT_OK, EXIT_BAD_INPUT, EXIT_STOPPED = 0, 2, 3


def _parse_set(items: list[str]) -> dict[str, object]:
    overrides: dict[str, object] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ScenarioError(f"--set {item!r}: expected FIELD.PATH=VALUE")
        try:
            overrides[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise ScenarioError(f"--set {item!r}: the value is not valid YAML") from None
    return overrides


def _default_out_dir(name: str) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{stamp}-{name}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = base.with_name(f"{base.name}-{k}")
    return out


def cmd_run(args: argparse.Namespace) -> int:
    from satfault_drake.scenario import load_scenario
    from satfault_drake.simulate import run_simulation, write_run

    scenario = load_scenario(args.scenario, overrides=_parse_set(args.set))
    out = Path(args.out) if args.out else _default_out_dir(scenario.name)
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not args.force:
        raise ScenarioError(
            f"--out {out}: exists and is not empty; allowed: a new or empty "
            "folder, or --force to replace it"
        )
    show = not args.quiet and sys.stderr.isatty()
    result = run_simulation(scenario, progress=show)
    write_run(result, out, force=args.force)
    s = result.summary
    m = s["metrics"]
    if s["status"] != "completed":
        print(
            f"satfault: run {s['status']} at t = {s['t_end']:.4g} s: {s['reason']} "
            f"(log kept in {out})",
            file=sys.stderr,
        )
        return EXIT_STOPPED
    if not args.quiet:
        print(
            f"{scenario.name}: {s['status']}, t_end = {s['t_end']:g} s, wall {s['wall_s']:.2f} s "
            f"(build {s['build_s']:.3f} s); mean ‖e‖ over the last {m['tail_s']:g} s = "
            f"{m['mean_e_tail']:.3e} m; max |τ_applied| = "
            f"{', '.join(f'{x:.3g}' for x in m['max_abs_tau_applied'])} N·m -> {out}"
        )
    return EXIT_OK


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="satfault",
        description="Adaptive tracking control under actuator saturation and partial loss of "
        "effectiveness (Ngo & Liu, JDSMC 2024), simulated as Drake block diagrams.",
        epilog="example: satfault run diagrams/fig3_proposed_sat_fault.yaml --out runs/fig3",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run = sub.add_parser(
        "run",
        help="run a scenario and write its log.npz, summary.json and scenario.yaml",
        description="Runs a scenario YAML file and writes DIR/log.npz, DIR/summary.json and the "
        "resolved DIR/scenario.yaml (which reruns it exactly).",
        epilog="example: satfault run diagrams/ideal.yaml --out runs/ideal "
        "--set actuator.u_max=[20,20]",
    )
    run.add_argument("scenario", help="the scenario YAML file")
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
    run.add_argument("--quiet", action="store_true", help="no progress bar, no result line")
    run.set_defaults(func=cmd_run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ScenarioError as e:
        print(f"satfault: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except FileExistsError as e:
        print(f"satfault: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("satfault: interrupted", file=sys.stderr)
        return EXIT_STOPPED


if __name__ == "__main__":
    sys.exit(main())
