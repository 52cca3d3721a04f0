"""The public API's docstrings: Google style, with Args, Returns and Raises.

ruff's D417 (pyproject.toml) holds every Args section to the signature across the package;
this holds the public functions to having the sections at all: what `satfault_drake` and
`satfault_drake.sweep` export.
"""

from __future__ import annotations

import inspect
import re

import pytest

import satfault_drake
import satfault_drake.sweep

PUBLIC = [
    (f"{module.__name__}.{name}", getattr(module, name))
    for module in (satfault_drake, satfault_drake.sweep)
    for name in module.__all__
    if not name.startswith("_") and inspect.isfunction(getattr(module, name, None))
]
SECTION = re.compile(r"^\s*(Args|Returns|Yields|Raises):\s*$", re.M)


def sections(doc: str) -> dict[str, str]:
    parts = SECTION.split(doc)
    return {parts[k]: parts[k + 1] for k in range(1, len(parts) - 1, 2)}


def test_there_are_public_functions():
    names = [name for name, _ in PUBLIC]
    assert "satfault_drake.load_scenario" in names and "satfault_drake.simulate" in names


@pytest.mark.parametrize(("name", "function"), PUBLIC, ids=[n for n, _ in PUBLIC])
def test_public_function_documents_its_arguments_result_and_errors(name, function):
    doc = inspect.getdoc(function) or ""
    found = sections(doc)
    signature = inspect.signature(function)
    parameters = [
        p.name
        for p in signature.parameters.values()
        if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD) and p.name not in ("self", "cls")
    ]
    if parameters:
        assert "Args" in found, f"{name}: no Args section"
        for parameter in parameters:
            assert re.search(rf"^\s+{parameter}\b", found["Args"], re.M), (name, parameter)
    if signature.return_annotation not in (None, "None", inspect.Signature.empty):
        assert "Returns" in found or "Yields" in found, f"{name}: no Returns section"
    assert "Raises" in found, f"{name}: no Raises section"
