"""``satfault list``: the bundled scenarios and sweeps, each with its description."""

from __future__ import annotations

import argparse

from satfault_drake import files
from satfault_drake.cli.common import EXIT_OK, subparser
from satfault_drake.files import bundled_dir, one_line


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault list`` (its options, its handler) to the subcommands ``sub``."""
    listing = subparser(
        sub,
        "list",
        "list the bundled scenarios and sweeps, each with its description",
        "Lists the scenario and sweep files bundled with the package, by the name that every "
        "SCENARIO (and sweep) argument takes, each with its one-line description.",
        "examples:\n  satfault list",
    )
    listing.set_defaults(func=cmd_list)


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
