"""Fuzzing every field of the scenario schema (hypothesis), found by walking its dataclasses.

Each field is given values of every kind: plausible ones near its default, any number
(non-finite, huge, subnormal, integers beyond a float), other types (text, true, null, lists,
mappings), lists of other sizes, text that is not text (lone surrogates, control characters),
and lists nested deeper than the YAML bound. Through ``satfault run --set`` each example must
end completed, stopped with a status, or refused with one line and exit 2 (nothing written):
never another exception. Whole scenario files made of the same values, sections nested as
the schema nests them or not, must load or be refused with one line.

The valid choices of the costly fields are their cheap ones (the bundled two-link arm, the
analytic regressor, no compiled backend: the fuzz is about the checks, not the compiler), and
the runs are short and wall-capped. CI runs a fixed number of examples with a fixed seed;
``SATFAULT_FUZZ_EXAMPLES=2000 python -m pytest tests/test_fuzz_schema.py -n 0`` runs more, with
fresh random examples.
"""

from __future__ import annotations

import contextlib
import dataclasses as dc
import io
import json
import math
import os
import time
import typing

import yaml
from conftest import DIAGRAMS
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from satfault_drake import cli
from satfault_drake.files import MAX_YAML_DEPTH, BadInput
from satfault_drake.robot import ACTUATE
from satfault_drake.scenario import (
    INTEGRATION_SCHEMES,
    LAWS,
    QR_DDOT_FORMS,
    SIGN_FUNCTIONS,
    TIME_MODELS,
    VELOCITY_ESTIMATES,
    Scenario,
    _optional_of,
    _schema_fields,
    load_scenario,
)
from satfault_drake.simulate import STOP_STATUSES

FIG3 = DIAGRAMS / "fig3_proposed_sat_fault.yaml"
EXAMPLES = int(os.environ.get("SATFAULT_FUZZ_EXAMPLES", "0")) or None
WALL_CAP = 1.0  # limits.max_wall_time of every run, unless the example sets it [s]
# Building, the pre-run checks and writing come on top of the capped simulation.
SLACK = 20.0


def walk(schema: type, path: str = "") -> dict[str, typing.Any]:
    """Every leaf field of the schema (a number, text, a list...) by its dotted path, with its
    type and default; the optional sections' fields with their sections' defaults."""
    out: dict[str, typing.Any] = {}
    defaults = _optional_of(schema)()
    for name, tp in _schema_fields(schema).items():
        full = f"{path}.{name}" if path else name
        inner = _optional_of(tp)
        if dc.is_dataclass(inner) or hasattr(inner, "__fields__"):
            out |= walk(inner, full)
        else:
            out[full] = (tp, getattr(defaults, name))
    return out


LEAVES = walk(Scenario)
HARMONIC = {"amplitude": [0.1, 0.1], "frequency": [1.0, 2.0], "phase": [0.0, 0.0]}

# The text fields that take one of a few values: those (the cheap ones), and any text.
CHOICES = {
    "controller.law": LAWS,
    "controller.qr_ddot": QR_DDOT_FORMS,
    "controller.sign_function": SIGN_FUNCTIONS,
    "time_model.kind": TIME_MODELS,
    "backend": ("symbolic", "python", "fused"),
    "robot.regressor": ("analytic",),
    "robot.actuate": ACTUATE,
    "robot.urdf": ("package://satfault_drake/models/two_link.urdf", "no/such.urdf"),
    "robot.end_effector_frame": ("ee", "link2", "base", "nowhere"),
    "robot.base_link": ("", "base", "link1"),
    "sensing.velocity": VELOCITY_ESTIMATES,
    "simulator.integration_scheme": INTEGRATION_SCHEMES,
}
# Plausible values where scaling the default is not (a long run, or a run paced slower).
PLAUSIBLE = {
    "duration": st.floats(0.01, 0.1),
    "limits.max_wall_time": st.floats(0.05, WALL_CAP),
    "simulator.target_realtime_rate": st.sampled_from([0.0, 0.5, 1.0, 100.0]),
}

NOT_TEXT = ["\ud800", "a\udfffb", "a\x00b", "\x1b[31m", "tab\there", "line\nbreak", "\u202e"]
ODD_NUMBERS = [
    math.nan, math.inf, -math.inf, 1e308, -1e308, 1.8e308, 5e-324, -0.0, 0.0, -1.0, 1e-300,
    10**400, -(10**400), 2**63, 2**64 + 1,
]  # fmt: skip
numbers = st.one_of(st.floats(), st.integers(), st.sampled_from(ODD_NUMBERS), st.floats(-1e3, 1e3))


def nested(depth: int) -> typing.Any:
    value: typing.Any = 0.5
    for _ in range(depth):
        value = [value]
    return value


others = st.one_of(
    st.sampled_from([None, True, False, "", "text", "1.0", [], {}, {"x": 1}, [[1.0]], [None]]),
    st.sampled_from(NOT_TEXT),
    st.text(max_size=20),
    st.integers(2, MAX_YAML_DEPTH + 20).map(nested),
    st.integers(10, 3000).map(lambda n: [1.0] * n),  # long lists
    st.integers(100, 20_000).map(lambda n: "x" * n),  # long text (--set takes 16 k)
    st.dictionaries(st.text(max_size=4), numbers, max_size=3),
)


def plausible(path: str, tp: typing.Any, default: typing.Any) -> st.SearchStrategy:
    if path in PLAUSIBLE:
        return PLAUSIBLE[path]
    if path in CHOICES:
        return st.sampled_from(CHOICES[path])
    scale = st.sampled_from([0.0, 0.5, 1.0, 1.0, 2.0, 10.0])
    tp = _optional_of(tp)
    if typing.get_origin(tp) is list:
        (item,) = typing.get_args(tp)
        if item is float:
            size = len(default) or 2  # a device section's lists: one per joint
            base = default or [1.0] * size
            return st.lists(scale, min_size=size, max_size=size).map(
                lambda s: [b * k for b, k in zip(base, s, strict=True)]
            )
        if item is int:
            return st.sampled_from([[0, 2], [0, 1], [2, 0], [0], [0, 1, 2]])
        if item is str:
            return st.sampled_from([[], ["."], ["no/such/folder"]])
        return st.lists(st.just(HARMONIC), max_size=2)  # harmonics
    if tp is float:
        return scale.map(lambda k: default * k if default else k * 0.1)
    if tp is int:
        return st.sampled_from([default, default + 1, max(default - 1, 0), 2 * default])
    if tp is bool:
        return st.booleans()
    return st.text(max_size=20)


def values(path: str, tp: typing.Any, default: typing.Any) -> st.SearchStrategy:
    """Values of every kind for the field: plausible, any number, any list, another type."""
    kinds = [plausible(path, tp, default)] * 4 + [numbers, others]
    if typing.get_origin(_optional_of(tp)) is list:
        kinds += [
            st.lists(numbers, max_size=5),
            st.lists(st.one_of(numbers, others), max_size=4),
            st.lists(st.fixed_dictionaries({}, optional=HARMONIC_VALUES), max_size=3),
        ]
    return st.one_of(*kinds)


HARMONIC_VALUES = {name: st.lists(numbers, max_size=3) for name in HARMONIC}
FIELDS = sorted(LEAVES)
VALUES = {path: values(path, *LEAVES[path]) for path in FIELDS}
overrides = st.lists(st.sampled_from(FIELDS), min_size=1, max_size=3, unique=True).flatmap(
    lambda chosen: st.fixed_dictionaries({k: VALUES[k] for k in chosen})
)


class _Dumper(yaml.SafeDumper):  # type: ignore[misc]
    """Every value written out (a value drawn twice is one object: no alias for it)."""

    def ignore_aliases(self, data: typing.Any) -> bool:
        return True


def dump(value: typing.Any, **style: typing.Any) -> str:
    text: str = yaml.dump(value, Dumper=_Dumper, width=math.inf, **style)
    return text


def as_yaml(value: typing.Any) -> str:
    return dump(value, default_flow_style=True).removesuffix("...\n").strip()


def test_the_walk_reaches_every_section():
    sections = {p.rsplit(".", 1)[0] for p in FIELDS if "." in p}
    nested = {"controller.gains", "sensing", "friction", "actuation", "simulator", "limits"}
    assert nested <= sections
    assert {"trajectory.harmonics", "controller.gains.K_s", "name", "backend"} <= set(FIELDS)


@settings(
    max_examples=EXAMPLES or 60,
    deadline=None,
    database=None,
    derandomize=EXAMPLES is None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(fields=overrides)
def test_any_value_of_any_field_ends_cleanly(tmp_path, fields):
    out = tmp_path / f"run-{time.monotonic_ns()}"
    argv = ["run", str(FIG3), "--out", str(out), "--quiet"]
    for field, value in {"duration": 0.05, "limits.max_wall_time": WALL_CAP, **fields}.items():
        argv += ["--set", f"{field}={as_yaml(value)}"]
    stderr = io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(argv)  # an uncaught exception here fails the test with its traceback
    elapsed = time.perf_counter() - start
    lines = stderr.getvalue().splitlines()

    assert elapsed < WALL_CAP + SLACK, f"{elapsed:.1f} s for {fields}"
    assert code in (0, 2, 3), (code, lines)
    assert all(line.startswith("satfault: ") for line in lines), lines
    problems = [line for line in lines if not line.startswith("satfault: warning: ")]
    if code == 2:
        event("refused: " + (problems[0].split(":")[2].strip() if problems else "?"))
        assert len(problems) == 1 and problems[0].startswith("satfault: error: "), lines
        assert not out.exists()
        return
    summary = json.loads((out / "summary.json").read_text())
    event(f"ran: {summary['status']}")
    if code == 0:
        assert problems == [] and summary["status"] == "completed"
    else:
        assert len(problems) == 1, lines
        assert summary["status"] in STOP_STATUSES and summary["status"] in problems[0]


# --------------------------------------------------------------------------------------------
# Whole files: the fields nested as sections (or a section given as something else).


def document(fields: dict[str, typing.Any]) -> dict[str, typing.Any]:
    """The fields as nested mappings, a section replaced by its value where one is a leaf of
    another's path (the later wins)."""
    root: dict[str, typing.Any] = {}
    for path, value in fields.items():
        *sections, name = path.split(".")
        node = root
        for key in sections:
            if not isinstance(node.get(key), dict):
                node[key] = {}
            node = node[key]
        node[name] = value
    return root


sections = st.sampled_from(sorted({p.split(".")[0] for p in FIELDS if "." in p}))
files = st.one_of(
    overrides.map(document),
    st.tuples(overrides.map(document), sections, others).map(lambda t: {**t[0], t[1]: t[2]}),
)


@settings(max_examples=EXAMPLES or 80, deadline=None, database=None, derandomize=EXAMPLES is None)
@given(data=files, twice=st.booleans())
def test_any_scenario_file_loads_or_is_one_line(data, twice):
    text = dump(data)
    if twice:  # a top-level key given again at the end
        text += dump({next(iter(data)): None})
    try:
        scenario = load_scenario(data=text)
    except BadInput as e:
        event("refused: " + str(e).split(":")[0])
        assert str(e) and "\n" not in str(e)
        if twice and "nested more than" not in str(e):
            assert "is given twice" in str(e), e
        return
    event("loaded")
    assert not twice
    assert isinstance(scenario, Scenario)
