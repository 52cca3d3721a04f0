"""The compiled backend: the fused controller's loop written out as C by the project's own
generator (satfault_drake/systems/compiled.py), compiled by the machine's C compiler, and
called from one Python LeafSystem.

The generator is checked against Drake's own evaluation of each kind of expression; the
backend against the fused backend's runs (the same expressions, so the same logs up to
rounding) and against the goldens (tests/test_fused.py runs every scenario the fused backends
can run on both).
"""

from __future__ import annotations

import functools
import os
import re
import subprocess
import sys

import numpy as np
import pydrake.symbolic as sym
import pytest
from conftest import BACKEND_CASES, assert_backends_agree, scenario_path

from satfault_drake.bench import count_callbacks
from satfault_drake.diagram import build_diagram
from satfault_drake.scenario import ScenarioError, load_scenario
from satfault_drake.simulate import run_simulation
from satfault_drake.systems import compiled
from satfault_drake.systems.fused import CompiledReadout

x, y, z = (sym.Variable(name) for name in "xyz")
t = sym.Variable("t")
# Every kind of expression and formula the generator writes, each next to the inputs where
# it is defined (x, y in (0.1, 0.9), z in (-2, 2)).
EXPRESSIONS = [
    3.5 + 2 * x - 0.25 * y * z,
    -1.5 * x**2 * y**3 / (1 + z**2),
    sym.pow(x, y) + sym.pow(y, -0.5),
    sym.abs(z) + sym.exp(z) + sym.log(x) + sym.sqrt(y),
    sym.sin(z) * sym.cos(x) - sym.tan(y),
    sym.asin(x) + sym.acos(y) + sym.atan(z) + sym.atan2(z, x),
    sym.sinh(z) + sym.cosh(z) * sym.tanh(z),
    sym.ceil(3 * z) - sym.floor(3 * z) + sym.min(x, y) * sym.max(y, z),
    sym.if_then_else(z > 0, x, y) + sym.if_then_else(z <= x, 2.0, -2.0),
    sym.if_then_else(sym.logical_and(z >= 0, x < y), 1.0, 0.0),
    sym.if_then_else(sym.logical_or(sym.logical_not(z == 0), x != y), t, -t),
    sym.Expression(7.25),
    sym.Expression(y),
]


def _kernel(outputs, levels=()):  # noqa: ANN001, ANN202
    source = compiled.c_source([x, y, z], t, list(levels), list(outputs))
    return compiled.compile_kernel(source, "loop", 3, len(outputs))


def _call(kernel, u, time, size):  # noqa: ANN001, ANN202
    u = np.ascontiguousarray(u, dtype=float)
    out = np.zeros(size)
    kernel(u, time, out)
    return out


def test_the_generated_c_gives_drakes_values_for_every_kind_of_expression():
    kernel = _kernel(EXPRESSIONS)
    rng = np.random.default_rng(7)
    for _ in range(200):
        u = np.array([rng.uniform(0.1, 0.9), rng.uniform(0.1, 0.9), rng.uniform(-2, 2)])
        time = rng.uniform(0, 10)
        env = {x: u[0], y: u[1], z: u[2], t: time}
        expected = np.array([e.Evaluate(env) for e in EXPRESSIONS])
        got = _call(kernel, u, time, len(EXPRESSIONS))
        np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-15)


def test_the_branches_and_min_max_follow_drake_at_their_switch_points():
    kernel = _kernel(EXPRESSIONS)
    for u in ([0.5, 0.5, 0.0], [0.3, 0.7, 0.3], [0.7, 0.3, 0.7]):  # z = 0, z = x, x = y ...
        env = {x: u[0], y: u[1], z: u[2], t: 1.0}
        expected = np.array([e.Evaluate(env) for e in EXPRESSIONS])
        np.testing.assert_allclose(_call(kernel, u, 1.0, len(EXPRESSIONS)), expected, rtol=1e-14)


def test_shared_values_of_the_levels_are_computed_first_and_read_by_name():
    a, b = sym.Variable("a"), sym.Variable("b")
    levels = [[(a, sym.sin(x) + y)], [(b, a * a + z)]]
    kernel = _kernel([a + b, b * 2, sym.Expression(a)], levels)
    u = np.array([0.3, 0.4, -1.2])
    av = np.sin(0.3) + 0.4
    bv = av * av - 1.2
    np.testing.assert_allclose(_call(kernel, u, 0.0, 3), [av + bv, 2 * bv, av], rtol=1e-15)


def test_a_division_by_zero_gives_ieee_inf_where_drakes_interpreter_throws():
    """The difference the module docstring states: the run guard then sees a non-finite
    value, where the interpreted backends stop with Drake's error."""
    e = 1.0 / x
    with pytest.raises(RuntimeError):
        e.Evaluate({x: 0.0})
    assert _call(_kernel([e]), [0.0, 0.5, 0.5], 0.0, 1)[0] == np.inf


def test_a_compiler_error_is_reported_in_one_line():
    with pytest.raises(compiled.CompileError, match=r"^backend compiled: \S+ failed: .*error"):
        compiled.compile_kernel("this is not C", "loop", 1, 1)


def test_a_failing_compiler_stops_the_run_in_one_line_before_anything_is_written(tmp_path):
    fake = tmp_path / "cc"
    fake.write_text("#!/bin/sh\necho 'cc: fatal error: out of licences' >&2\nexit 1\n")
    fake.chmod(0o755)
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "satfault_drake", "run", "fig3_proposed_sat_fault",
         "--set", "backend=compiled", "--set", "duration=0.1", "--out", str(out)],
        capture_output=True, text=True, timeout=120, env={**os.environ, "CC": str(fake)},
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "satfault: error: backend compiled: cc failed: cc: fatal error: out of licences"
    ]
    assert not out.exists()


def test_the_loop_is_one_optimized_compile_and_its_readouts_another(monkeypatch):
    sources = []
    original = compiled.compile_library

    def counted(source, entry_points=(), flags=compiled.CFLAGS):  # noqa: ANN001, ANN202
        sources.append((source, flags))
        return original(source, entry_points, flags)

    monkeypatch.setattr(compiled, "compile_library", counted)
    over = {"backend": "compiled", "controller.gains.K": 101.0}  # a source not yet compiled
    build_diagram(load_scenario(scenario_path("fig3_proposed_sat_fault"), overrides=over))
    assert [flags for _, flags in sources] == [compiled.CFLAGS, compiled.READOUT_CFLAGS]
    (loop, _), (readouts, _) = sources
    assert loop.count("void hot(") == 1 and "readout" not in loop
    assert len(re.findall(r"void readout\d+\(", readouts)) == 2  # the log's and J's
    assert "void hot(" not in readouts


def test_a_library_is_compiled_once_per_process():
    source = compiled.c_source([x, y, z], t, [], [x + y + z + 0.125])
    assert compiled.compile_library(source) is compiled.compile_library(source)


def test_the_loop_is_called_as_an_extension_modules_function_where_pythons_headers_are():
    """The loop's entry point skips ctypes (about 3 µs a call in a simulation's loop); it
    gives the ctypes function's values, and refuses arrays of the wrong size or type."""
    assert compiled.python_include() is not None  # this machine has Python.h
    source = compiled.c_source([x, y, z], t, [], EXPRESSIONS, "kinds")
    library = compiled.compile_library(source, [("kinds", 3, len(EXPRESSIONS))])
    assert library.module is not None
    fast = compiled.kernel(library, "kinds", 3, len(EXPRESSIONS), source.constants)
    assert isinstance(fast, functools.partial)  # the parameter array bound to the function
    assert type(fast.func).__name__ == "builtin_function_or_method"
    plain = compiled.compile_library(source)
    slow = compiled.kernel(plain, "kinds", 3, len(EXPRESSIONS), source.constants)
    assert type(slow).__name__ == "function"  # the ctypes call behind the arrays' check
    u = np.array([0.3, 0.6, -1.1])
    np.testing.assert_array_equal(
        _call(fast, u, 2.5, len(EXPRESSIONS)), _call(slow, u, 2.5, len(EXPRESSIONS))
    )
    for call in (fast, slow):
        with pytest.raises(ValueError, match="u must be 3 and y 13 float64 values"):
            call(np.zeros(2), 0.0, np.zeros(len(EXPRESSIONS)))
        with pytest.raises(ValueError, match="u must be 3 and y 13 float64 values"):
            call(u, 0.0, np.zeros(len(EXPRESSIONS), dtype=np.float32))
    with pytest.raises(TypeError):
        fast(u, "t", np.zeros(len(EXPRESSIONS)))
    # the parameter array: the source's values, no fewer
    short = source.constants[:-1]
    with pytest.raises(ValueError, match="c must be the constants of its source"):
        compiled.kernel(library, "kinds", 3, len(EXPRESSIONS), short)(u, 0.0, np.zeros(13))
    with pytest.raises(ValueError, match="c must be the constants of its source"):
        compiled.kernel(plain, "kinds", 3, len(EXPRESSIONS), short)


def test_headers_that_do_not_compile_leave_the_library_to_ctypes(monkeypatch, tmp_path):
    (tmp_path / "Python.h").write_text("#error these headers are broken\n")
    monkeypatch.setattr(compiled, "python_include", lambda: str(tmp_path))
    source = compiled.c_source([x, y, z], t, [], [x * y - z + 0.375], "broken_headers")
    library = compiled.compile_library(source, [("broken_headers", 3, 1)])
    assert library.module is None
    call = compiled.kernel(library, "broken_headers", 3, 1, source.constants)
    np.testing.assert_allclose(_call(call, [0.5, 0.25, 1.0], 0.0, 1), [0.5 * 0.25 - 1.0 + 0.375])


def test_without_pythons_headers_the_loop_runs_through_ctypes(monkeypatch):
    monkeypatch.setattr(compiled, "python_include", lambda: None)
    over = {"backend": "compiled", "controller.gains.K": 102.0, "duration": 0.2}
    scenario = load_scenario(scenario_path("fig3_proposed_sat_fault"), overrides=over)
    built = build_diagram(scenario)
    hot = built.diagram.GetSubsystemByName("fused_controller_hot")
    assert type(hot._kernel).__name__ == "function"
    monkeypatch.undo()
    fast = run_simulation(scenario)
    slow = run_simulation(scenario, built=built)
    assert slow.summary["status"] == fast.summary["status"] == "completed"
    np.testing.assert_allclose(slow.log["q"], fast.log["q"], rtol=0, atol=1e-13)


@pytest.mark.parametrize("case", BACKEND_CASES)
def test_compiled_gives_the_fused_controllers_log(case):
    assert_backends_agree(case, ("fused", "compiled"), duration=0.3)


def test_the_compiled_loop_is_the_fused_controllers_with_one_compiled_system():
    scenario = load_scenario(
        scenario_path("fig3_proposed_sat_fault"), overrides={"backend": "compiled"}
    )
    built = build_diagram(scenario)
    controller = built.systems["fused_controller"]
    kinds = [type(s).__name__ for s in controller.GetSystems()]
    assert kinds.count("CompiledSystem") == 1
    assert "SymbolicVectorSystem" not in kinds  # the readouts are apart, run after the run
    assert isinstance(built.readout, CompiledReadout)
    # one Python call per evaluation: the compiled function's
    assert count_callbacks(scenario, 0.05)["callbacks_per_evaluation"] == pytest.approx(1.0)


@pytest.mark.parametrize("name", ["fig3_proposed_sat_fault", "fig1_law6_saturation"])
def test_the_compiled_readouts_give_the_symbolic_readouts_values(name):
    """The log's signals and the run guard's J, computed after the run from the logged
    inputs: compiled (one call for all samples) against the fused backend's Diagram."""
    built = {
        backend: build_diagram(load_scenario(scenario_path(name), overrides={"backend": backend}))
        for backend in ("fused", "compiled")
    }
    rng = np.random.default_rng(3)
    fused, comp = built["fused"], built["compiled"]
    assert comp.readout.signals == fused.readout.signals
    assert comp.readout.inputs == fused.readout.inputs
    width = sum(size for _, size in fused.readout.inputs)
    t = np.linspace(0.0, 5.0, 40)
    inputs = rng.normal(scale=0.5, size=(t.size, width))
    for readout in ("readout", "jacobian"):
        a = getattr(fused, readout).over(t, inputs)
        b = getattr(comp, readout).over(t, inputs)
        assert a.keys() == b.keys()
        for signal in a:
            np.testing.assert_allclose(b[signal], a[signal], rtol=1e-12, atol=1e-12,
                                       err_msg=signal)  # fmt: skip
        at = getattr(comp, readout).at(t[7], inputs[7])
        for signal in a:
            np.testing.assert_array_equal(at[signal], b[signal][7])


def test_the_compiled_loop_runs_on_a_discrete_plant_as_the_symbolic_blocks_do():
    over = {"robot.plant_time_step": 0.001, "duration": 0.3}
    logs = {}
    for backend in ("symbolic", "compiled"):
        scenario = load_scenario(
            scenario_path("fig3_proposed_sat_fault_1khz"), overrides={**over, "backend": backend}
        )
        result = run_simulation(scenario, warnings=[])
        assert result.summary["status"] == "completed"
        assert result.summary["stats"]["num_derivative_evaluations"] == 0
        logs[backend] = result.log
    for name in ("q", "v", "tau_cmd", "tau_applied", "theta_hat", "V"):
        np.testing.assert_allclose(logs["compiled"][name], logs["symbolic"][name], rtol=1e-9,
                                   atol=1e-9, err_msg=name)  # fmt: skip


def test_without_a_c_compiler_the_compiled_backend_is_refused_in_one_line(tmp_path):
    out = tmp_path / "run"
    env = {"PATH": "/nonexistent", "CC": "no-such-compiler", "HOME": str(tmp_path)}
    proc = subprocess.run(
        [sys.executable, "-m", "satfault_drake", "run", "fig3_proposed_sat_fault",
         "--set", "backend=compiled", "--out", str(out)],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    [line] = proc.stderr.strip().splitlines()
    assert line.startswith("satfault: error: backend:") and "C compiler" in line, line
    assert "use fused" in line
    assert not out.exists()


def test_the_compiler_is_cc_unless_the_user_names_one(monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler")
    assert compiled.compiler() is None  # the one named, or none: never another
    scenario = load_scenario(scenario_path("ideal"), overrides={"backend": "compiled"})
    with pytest.raises(ScenarioError, match="^backend: .*C compiler"):
        build_diagram(scenario)
    monkeypatch.delenv("CC")
    assert compiled.compiler() is not None  # this machine has one (the suite runs here)


def test_points_differing_in_numbers_alone_share_one_compiled_library(monkeypatch, tmp_path):
    """ū, δ and the gains are the compiled function's parameter array, not constants of its
    C: a second point of a sweep over them compiles nothing, and runs on its own numbers (its
    log is the fused backend's of the same point, and not the first point's)."""
    monkeypatch.setenv("SATFAULT_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(compiled, "_LIBRARIES", {})
    builds, sources = [], []
    build, c_source = compiled._build, compiled.c_source

    def counted_build(*args):  # noqa: ANN002, ANN202
        builds.append(args)
        return build(*args)

    def spy(*args):  # noqa: ANN002, ANN202
        sources.append(c_source(*args))
        return sources[-1]

    monkeypatch.setattr(compiled, "_build", counted_build)
    monkeypatch.setattr(compiled, "c_source", spy)
    points = [
        {},
        {
            "actuator.u_max": [18.0, 21.0],
            "actuator.delta": [0.35, 0.1],
            "controller.gains.K_s": [6.5, 4.0],
            "controller.gains.K": 90.0,  # (and K_delta: the gates of (19) and (20) one value)
            "controller.gains.K_delta": 90.0,
        },
    ]
    logs = {}
    for k, point in enumerate(points):
        for backend in ("compiled", "fused"):
            over = {**point, "backend": backend, "duration": 0.5}
            scenario = load_scenario(scenario_path("fig3_proposed_sat_fault"), overrides=over)
            result = run_simulation(scenario, warnings=[])
            assert result.summary["status"] == "completed"
            logs[k, backend] = result.log
        if k == 0:
            assert len(builds) == 2  # the loop and the readouts, compiled for the first point
    assert len(builds) == 2  # the second point: none
    first, second = sources[:3], sources[3:]  # the loop's, the log's and J's functions
    assert len(second) == 3 and first == second  # the same C...
    assert any(
        not np.array_equal(a.constants, b.constants) for a, b in zip(first, second, strict=True)
    )  # ...and other numbers
    for k in range(len(points)):
        for signal in ("q", "v", "tau_cmd", "tau_applied", "theta_hat", "delta_hat"):
            np.testing.assert_allclose(logs[k, "compiled"][signal], logs[k, "fused"][signal],
                                       rtol=0, atol=1e-9, err_msg=signal)  # fmt: skip
    assert np.abs(logs[0, "compiled"]["tau_applied"] - logs[1, "compiled"]["tau_applied"]).max() > 1
