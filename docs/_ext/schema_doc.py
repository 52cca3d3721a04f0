"""The scenario and sweep file references, generated from their dataclass schemas.

``.. schema:: satfault_drake.scenario:Scenario`` walks the dataclass tree and writes one
definition per field: its dotted name, its type, its default, and the comment that stands
above it in the source (every field of the schema is commented there). The reference is
the schema itself, so it cannot drift from it.
"""

from __future__ import annotations

import dataclasses as dc
import importlib
import inspect
import re
import types
import typing
from typing import Any

from docutils import nodes
from sphinx.util.docutils import SphinxDirective

_FIELD = re.compile(r"^\s+(?P<name>[A-Za-z_]\w*)\s*:\s*[^=]")


def field_comments(cls: type) -> dict[str, str]:
    """The comment block above each field of a dataclass, in its source."""
    try:
        lines, _ = inspect.getsourcelines(cls)
    except (OSError, TypeError):
        return {}
    comments: dict[str, str] = {}
    block: list[str] = []
    shared = ""  # a field right under a commented one shares its comment
    for line in lines[1:]:
        stripped = line.strip()
        if stripped.startswith("#"):
            block.append(stripped.lstrip("#").strip())
            continue
        match = _FIELD.match(line)
        if match and (block or shared):
            shared = " ".join(block) if block else shared
            comments.setdefault(match["name"], shared)
        else:
            shared = ""
        block = []
    return comments


def _hints(cls: type) -> dict[str, Any]:
    module = importlib.import_module(cls.__module__)
    return typing.get_type_hints(cls, vars(module))


def _dataclasses_in(tp: Any) -> list[type]:
    """The dataclasses a field's type holds (itself, a list's item, a union's variants)."""
    if dc.is_dataclass(tp) and isinstance(tp, type):
        return [tp]
    out: list[type] = []
    for arg in typing.get_args(tp):
        out += _dataclasses_in(arg)
    return out


def type_name(tp: Any) -> str:
    """A field's type as a reader writes it in YAML terms."""
    if tp is type(None):
        return "null"
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(type_name(a) for a in typing.get_args(tp))
    if origin in (list, tuple):
        args = typing.get_args(tp)
        return f"list of {type_name(args[0])}" if args else "list"
    if origin is dict:
        key, value = typing.get_args(tp) or (str, Any)
        return f"mapping of {type_name(key)} to {type_name(value)}"
    if dc.is_dataclass(tp):
        return f"section {tp.__name__}"
    return {str: "text", float: "number", int: "integer", bool: "true/false"}.get(
        tp, getattr(tp, "__name__", str(tp))
    )


def _default(field: dc.Field[Any]) -> str:
    if field.default is not dc.MISSING:
        value = field.default
    elif field.default_factory is not dc.MISSING:
        value = field.default_factory()
    else:
        return "required"
    if dc.is_dataclass(value):
        return "its section's defaults"
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:57]}..."


def _inline(text: str) -> list[nodes.Node]:
    """Text with its `code` spans as literals."""
    out: list[nodes.Node] = []
    for k, part in enumerate(re.split(r"`([^`]*)`", text)):
        if part:
            out.append(nodes.literal(part, part) if k % 2 else nodes.Text(part))
    return out


def schema_nodes(cls: type, prefix: str = "") -> list[nodes.Node]:
    """The reference of one dataclass and of the sections it holds, depth first."""
    title = prefix or cls.__name__
    out: list[nodes.Node] = [nodes.rubric(title, title, ids=[nodes.make_id(f"schema-{title}")])]
    doc = inspect.getdoc(cls)
    if doc and not doc.startswith(cls.__name__ + "("):
        out.append(nodes.paragraph("", "", *_inline(" ".join(doc.split()))))
    comments = field_comments(cls)
    hints = _hints(cls)
    items = nodes.definition_list()
    nested: list[tuple[type, str]] = []
    for field in dc.fields(cls):
        tp = hints.get(field.name, field.type)
        dotted = f"{prefix}.{field.name}" if prefix else field.name
        inner = _dataclasses_in(tp)
        text = comments.get(field.name)
        if text is None and inner:
            text = f"A section: its fields are below, under `{dotted}`."
        if text is None:
            text = "Not described in the schema."
        term = nodes.term(
            "",
            "",
            nodes.literal(dotted, dotted),
            nodes.Text(f" ({type_name(tp)}; default {_default(field)})"),
        )
        items += nodes.definition_list_item(
            "", term, nodes.definition("", nodes.paragraph("", "", *_inline(text)))
        )
        nested += [(c, dotted) for c in inner]
    out.append(items)
    for inner_cls, dotted in nested:
        out += schema_nodes(inner_cls, dotted)
    return out


class SchemaDirective(SphinxDirective):
    """``schema`` directive, argument ``module:Class``: the reference of a dataclass schema."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        module_name, _, class_name = self.arguments[0].partition(":")
        cls = getattr(importlib.import_module(module_name), class_name)
        self.env.note_dependency(inspect.getsourcefile(cls) or "")
        return schema_nodes(cls)


def setup(app: Any) -> dict[str, Any]:
    app.add_directive("schema", SchemaDirective)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
