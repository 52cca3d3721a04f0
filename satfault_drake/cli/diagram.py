"""``satfault diagram``: a scenario's Drake block diagram as SVG."""

from __future__ import annotations

import argparse
from pathlib import Path

from satfault_drake.cli.common import (
    EXIT_OK,
    CliError,
    one_output,
    refuse_existing,
    subparser,
    write_outputs,
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault diagram`` (its options, its handler) to the subcommands ``sub``."""
    diagram = subparser(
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
    one_output(diagram, "FILE.svg", "the SVG file to write", required=True)
    diagram.set_defaults(func=cmd_diagram)


def cmd_diagram(args: argparse.Namespace) -> int:
    from satfault_drake.plotting import block_diagram_dot, dot_program, render_svg
    from satfault_drake.scenario import load_scenario

    out = Path(args.out)
    if out.suffix.lower() != ".svg":
        raise CliError(f"--out {out}: expected a file name ending in .svg")
    (target,) = refuse_existing([out], args.force)
    scenario = load_scenario(args.scenario)  # the input first: a missing file is its error
    dot_program()  # then, before building anything, a missing graphviz
    svg = render_svg(block_diagram_dot(scenario))
    write_outputs({target: lambda f: f.write(svg)}, args.force)
    print(out)
    return EXIT_OK
