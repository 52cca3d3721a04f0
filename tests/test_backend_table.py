"""A backend is one value in one table (satfault_drake/systems/backends.py): no other module
compares a backend's name, and a backend added to the table alone runs end to end."""

import ast
from pathlib import Path

import numpy as np
from conftest import scenario_path

import satfault_drake
from satfault_drake.scenario import ScenarioError, load_scenario
from satfault_drake.simulate import run_simulation
from satfault_drake.systems import backends
from satfault_drake.systems.backends import BACKENDS, Backend

PACKAGE = Path(satfault_drake.__file__).parent
TABLE = PACKAGE / "systems" / "backends.py"
NAMES = set(BACKENDS)


def _names_in(node: ast.expr) -> list[str]:
    """The backend names a comparison's operand is, or lists (a tuple, list or set literal)."""
    items = node.elts if isinstance(node, ast.Tuple | ast.List | ast.Set) else [node]
    return [i.value for i in items if isinstance(i, ast.Constant) and i.value in NAMES]


def name_comparisons(source: str) -> list[tuple[int, str]]:
    """(line, name) of each ``==``, ``!=``, ``in`` or ``not in`` with a backend's name."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare) and all(
            isinstance(op, ast.Eq | ast.NotEq | ast.In | ast.NotIn) for op in node.ops
        ):
            for operand in [node.left, *node.comparators]:
                found += [(node.lineno, name) for name in _names_in(operand)]
    return found


def test_the_finder_finds_a_backends_name_compared():
    assert name_comparisons('if backend == "compiled":\n    pass') == [(1, "compiled")]
    assert name_comparisons('x = b in ("fused", "compiled")') == [(1, "fused"), (1, "compiled")]
    assert name_comparisons('x = "python" != b') == [(1, "python")]
    assert name_comparisons('x = {"backend": "fused"}') == []  # a value, not a comparison


def test_no_module_but_the_tables_compares_a_backends_name():
    compared = {
        str(path.relative_to(PACKAGE)): found
        for path in sorted(PACKAGE.rglob("*.py"))
        if path != TABLE and (found := name_comparisons(path.read_text(encoding="utf-8")))
    }
    assert compared == {}


def test_a_backend_added_to_the_table_runs_end_to_end(monkeypatch):
    """A new fusing backend is one entry of the table: a scenario names it, the diagram
    fuses on it, and it gives the fused backend's log bit for bit."""
    monkeypatch.setitem(BACKENDS, "fused_again", Backend("fused_again", fuses=True))
    logs = {}
    for name in ("fused", "fused_again"):
        scenario = load_scenario(
            scenario_path("fig3_proposed_sat_fault"),
            overrides={"backend": name, "duration": 0.05},
        )
        result = run_simulation(scenario, warnings=[])
        assert result.summary["status"] == "completed", result.summary["reason"]
        assert "fused_controller" in result.built.systems
        logs[name] = result.log
    for signal in ("q", "v", "tau_applied", "theta_hat", "delta_hat"):
        np.testing.assert_array_equal(logs["fused_again"][signal], logs["fused"][signal])


def test_an_unknown_backend_is_refused_naming_the_tables_backends():
    try:
        load_scenario(scenario_path("ideal"), overrides={"backend": "gpu"})
    except ScenarioError as e:
        assert str(e).startswith("backend: ") and all(name in str(e) for name in BACKENDS)
    else:
        raise AssertionError("backend: gpu was accepted")


def test_an_alias_without_its_first_choice_runs_on_the_next_with_a_note(monkeypatch):
    monkeypatch.setattr(backends, "compiler", lambda: None)
    chosen, note = BACKENDS["fastest"].resolve()
    assert chosen is BACKENDS["fused"] and BACKENDS["fastest"].available()
    assert note == (
        "backend: fastest runs on fused: no C compiler found for compiled (cc, gcc or clang "
        "on the PATH, or $CC)"
    )
    assert BACKENDS["symbolic"].resolve() == (BACKENDS["symbolic"], None)
