"""The parser the CLI reference is generated from: ``satfault``'s own, its texts made literal.

sphinx-argparse reads help texts as reStructuredText, where the CLI's plain-text ``|A - B|``
or ``rtol*|B|`` would be substitutions and emphasis. This returns the command's parser with
those characters escaped, so the reference shows the texts as ``satfault --help`` prints them.
"""

from __future__ import annotations

import argparse
import re

from satfault_drake import cli

_SPECIAL = re.compile(r"([\\*|`_])")


def _literal(text: str | None) -> str | None:
    return None if text is None else _SPECIAL.sub(r"\\\1", text)


def _examples(epilog: str | None) -> str | None:
    """An ``examples:`` epilog as a literal block, shown as ``--help`` prints it."""
    if epilog is None:
        return None
    head, _, body = epilog.partition("\n")
    lines = ["    " + line for line in body.splitlines()]
    return f"{_literal(head)}\n\n.. code-block:: text\n\n" + "\n".join(lines) + "\n"


def _escape(parser: argparse.ArgumentParser) -> None:
    parser.description = _literal(parser.description)
    parser.epilog = _examples(parser.epilog)
    for action in parser._actions:
        if action.help not in (None, argparse.SUPPRESS):
            action.help = _literal(action.help)
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                choice.help = _literal(choice.help)
            for sub in action.choices.values():
                _escape(sub)


def parser() -> argparse.ArgumentParser:
    """``satfault``'s parser, its help texts escaped for reStructuredText."""
    built = cli.make_parser()
    _escape(built)
    return built
