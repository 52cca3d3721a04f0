"""The Newton–Euler regressor on every backend: its staged symbolic form
(satfault_drake/rnea_symbolic.py) against the numpy reference, the C++ blocks built from it,
the compiled libraries' disk cache, and `backend: fastest`.

The compiled whole runs of the 6- and 7-joint arms against their goldens are in
tests/test_golden.py (conftest.COMPILED_RUNS)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import pydrake.symbolic as sym
import pytest
from conftest import satfault, scenario_path
from test_arms import ARM_CONFIGS, SMALL

from satfault_drake import checks
from satfault_drake.ops import StagedOps, expressions
from satfault_drake.robot import NewtonEulerRegressor, RobotModel
from satfault_drake.scenario import RobotConfig, dump_scenario, load_scenario
from satfault_drake.simulate import run_simulation
from satfault_drake.systems import backends, compiled, regressor, task_space_reference
from satfault_drake.systems.block import Setup
from satfault_drake.systems.plan import _cost
from satfault_drake.systems.symbolic import symbolic_system

ARMS = {**SMALL, **ARM_CONFIGS}


def _states(n: int, count: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    rng = np.random.default_rng(seed)
    return [
        (rng.uniform(-np.pi, np.pi, n), rng.normal(size=n), rng.normal(size=n), rng.normal(size=n))
        for _ in range(count)
    ]


def _evaluate(ops: StagedOps, exprs: np.ndarray, env: dict) -> np.ndarray:
    """Staged expressions at the inputs ``env``: each stage from the ones before it."""
    env = dict(env)
    for variables, values in ops.stages:
        for v, e in zip(variables, values, strict=True):
            env[v] = e.Evaluate(env)
    exprs = np.asarray(exprs, dtype=object)
    return np.array([e.Evaluate(env) for e in exprs.ravel()]).reshape(exprs.shape)


@pytest.fixture(scope="module")
def every_arm() -> dict[str, tuple[RobotModel, NewtonEulerRegressor]]:
    out = {}
    for name, cfg in ARMS.items():
        robot = RobotModel(RobotConfig(**cfg))
        reg = robot.regressor
        out[name] = (robot, reg if isinstance(reg, NewtonEulerRegressor) else None)
        if out[name][1] is None:  # the small arms keep their symbolic regressor: theirs too
            out[name] = (robot, NewtonEulerRegressor(robot.plant))
    return out


@pytest.mark.parametrize("name", list(ARMS))
def test_the_staged_regressor_kinematics_and_m_equal_numpy_at_random_states(every_arm, name):
    robot, reg = every_arm[name]
    n = robot.n
    q, v, b, a = (expressions(sym.MakeVectorVariable(n, k)) for k in ("q", "v", "b", "a"))
    ops = StagedOps("test")
    Y = reg.staged.regressor(ops, q, v, b, a)
    body, point = reg.model.point_on(robot.plant.GetFrameByName(robot.config.end_effector_frame))
    x, J, Jd = reg.staged.kinematics(ops, q, v, body, point)
    M = reg.staged.mass_matrix(ops, q)
    # Linear in the links: about n stages for each of Y, the kinematics and M, and no value's
    # expression grows with the arm (the unstaged recursion of 7 links has millions of nodes).
    assert len(ops.stages) <= 3 * n + 12
    largest = max(_cost(e) for _, values in ops.stages for e in values)
    assert largest <= 400, largest
    for qn, vn, bn, an in _states(n, 8, seed=30):
        env = {}
        for vec, values in ((q, qn), (v, vn), (b, bn), (a, an)):
            env.update(
                {next(iter(e.GetVariables())): float(x) for e, x in zip(vec, values, strict=True)}
            )
        Y_ref = reg(qn, vn, bn, an)
        Y_sym = _evaluate(ops, Y, env)
        assert np.abs(Y_sym - Y_ref).max() <= 1e-12 * np.abs(Y_ref).max(), name
        xn, Jn, Jdn = reg.model.kinematics(qn, vn, body, point)
        for got, want in ((x, xn), (J, Jn), (Jd, Jdn)):
            value = _evaluate(ops, got, env)
            assert np.abs(value - want).max() <= 1e-12 * max(1.0, np.abs(want).max()), name
        M_drake = robot.mass_matrix(qn)  # the plant's, an independent computation
        M_sym = _evaluate(ops, M, env)
        assert np.abs(M_sym - M_drake).max() <= 1e-12 * np.abs(M_drake).max(), name


@pytest.mark.parametrize("name", list(ARM_CONFIGS))
def test_the_arms_cpp_regressor_and_reference_blocks_give_the_python_blocks_values(name):
    scenario = load_scenario(scenario_path(f"{name}_proposed_sat_fault"))
    robot = RobotModel(scenario.robot)
    n, p = robot.n, robot.p
    setup = Setup(scenario, robot)
    blocks = [regressor.declare(setup), task_space_reference.declare(setup)]
    rng = np.random.default_rng(7)
    for block in blocks:
        diagram = symbolic_system(block)
        context = diagram.CreateDefaultContext()
        for _ in range(3):
            u = {k: rng.normal(size=size) * 0.5 for k, size in block.inputs.items()}
            u["state"][:n] = np.asarray(scenario.initial.q) + rng.normal(size=n) * 0.2
            for k, value in u.items():
                diagram.GetInputPort(k).FixValue(context, value)
            want, _ = block.equation(_numeric(), u, None, None)
            for port, value in want.items():
                got = diagram.GetOutputPort(port).Eval(context)
                scale = max(1.0, float(np.abs(value).max()))
                assert np.abs(got - np.ravel(value)).max() <= 1e-11 * scale, (block.name, port)
    assert p == 3


def _numeric():  # noqa: ANN202
    from satfault_drake.ops import NUMERIC

    return NUMERIC


def test_the_arm_on_the_symbolic_fused_and_compiled_backends_gives_the_python_log():
    over = {"duration": 0.02, "log_period": 0.002}
    logs = {}
    others = ("symbolic", "fused", *(["compiled"] if compiled.compiler() else []))
    for backend in ("python", *others):
        scenario = load_scenario(
            scenario_path("iiwa14_proposed_sat_fault"), overrides={**over, "backend": backend}
        )
        result = run_simulation(scenario)
        assert result.summary["status"] == "completed", backend
        logs[backend] = result.log
    for backend in others:
        for signal in ("q", "v", "tau_applied", "theta_hat", "V"):
            ref = logs["python"][signal]
            np.testing.assert_allclose(
                logs[backend][signal], ref, rtol=1e-9, atol=1e-9, err_msg=f"{backend} {signal}"
            )


@pytest.mark.skipif(compiled.compiler() is None, reason="needs a C compiler")
def test_a_compiled_library_is_cached_on_disk_and_built_again_when_corrupt(monkeypatch):
    x, y = sym.Variable("x"), sym.Variable("y")
    t = sym.Variable("t")
    source = compiled.c_source([x, y], t, [], [x * y + 0.8125], "cached")
    first = compiled.compile_library(source, [("cached", 2, 1)])
    assert list(compiled.kernel_cache_dir().glob("kernel-*.so"))
    compiled._LIBRARIES.clear()  # a new process, in effect: from the disk, no compile
    builds = []
    original = compiled._build

    def counted(*args):  # noqa: ANN002, ANN202
        builds.append(args)
        return original(*args)

    monkeypatch.setattr(compiled, "_build", counted)
    again = compiled.compile_library(source, [("cached", 2, 1)])
    assert builds == [] and again is not first
    assert Path(again.cdll._name).parent == compiled.kernel_cache_dir()  # loaded from there
    y_out = np.zeros(1)
    compiled.kernel(again, "cached", 2, 1, source.constants)(np.array([2.0, 3.0]), 0.0, y_out)
    assert y_out[0] == 6.8125
    # A truncated entry does not load: it is compiled and written again, whole. (A new file
    # in its place, as a crash while writing leaves it: the loaded one stays mapped.)
    library = Path(again.cdll._name)
    truncated = library.with_name("truncated.tmp")
    truncated.write_bytes(library.read_bytes()[:100])
    os.replace(truncated, library)
    compiled._LIBRARIES.clear()
    rebuilt = compiled.compile_library(source, [("cached", 2, 1)])
    assert len(builds) == 1
    digest = library.with_suffix(".sha256").read_text().split()[0]
    assert hashlib.sha256(library.read_bytes()).hexdigest() == digest
    compiled.kernel(rebuilt, "cached", 2, 1, source.constants)(np.array([1.0, 0.5]), 0.0, y_out)
    assert y_out[0] == 1.3125


def test_fastest_is_compiled_with_a_compiler_and_fused_in_one_line_without(monkeypatch):
    if compiled.compiler() is not None:
        assert checks.resolve_backend("fastest") == ("compiled", None)
    # (the backends' table asks for the compiler: systems/backends.py)
    monkeypatch.setattr(backends, "compiler", lambda: None)
    assert not backends.BACKENDS["compiled"].available()
    backend, note = checks.resolve_backend("fastest")
    assert backend == "fused"
    assert note is not None and "\n" not in note and "no C compiler" in note
    assert checks.resolve_backend("symbolic") == ("symbolic", None)


def test_backend_fastest_without_a_compiler_warns_once_and_runs(tmp_path):
    out = tmp_path / "run"
    r = satfault(
        "run",
        scenario_path("fig3_proposed_sat_fault"),
        "--set",
        "backend=fastest",
        "--set",
        "duration=0.05",
        "--out",
        out,
        env={**_environ(), "CC": str(tmp_path / "no-such-compiler")},
    )
    assert r.returncode == 0, r.stderr
    notes = [line for line in r.stderr.splitlines() if "backend: fastest" in line]
    assert notes == [
        "satfault: warning: backend: fastest runs on fused: no C compiler found for compiled "
        "(cc, gcc or clang on the PATH, or $CC)"
    ]
    assert (out / "summary.json").is_file()


def _environ() -> dict:
    return dict(os.environ)


@pytest.mark.skipif(compiled.compiler() is None, reason="needs a C compiler")
def test_the_arms_compiled_loop_is_the_same_c_at_every_build(monkeypatch):
    """The same scenario generates the same C (to the sign of a zero), so a new process finds
    its library in the disk cache instead of compiling it again."""
    from satfault_drake.diagram import build_diagram

    sources = []
    original = compiled.compile_library

    def spy(source, entry_points=(), flags=compiled.CFLAGS):  # noqa: ANN001, ANN202
        sources.append(source)
        return original(source, entry_points, flags)

    monkeypatch.setattr(compiled, "compile_library", spy)
    scenario = load_scenario(
        scenario_path("iiwa14_proposed_sat_fault"), overrides={"backend": "compiled"}
    )
    for _ in range(2):
        compiled._LIBRARIES.clear()
        build_diagram(scenario, RobotModel(scenario.robot))
    assert len(sources) == 4  # the loop's and the readouts', twice
    assert sources[:2] == sources[2:]


def test_the_base_columns_are_cached_by_the_kinematics_not_the_masses(monkeypatch):
    """A second build of the 7-joint arm with other masses reuses its base columns (the
    regressor, a function of the kinematics, is not evaluated again) and gives the Θ of a build
    without the cache, bit for bit; another arm, or the same arm with other gravity, does
    not hit the entry."""
    import satfault_drake.rnea_regressor as ne

    monkeypatch.setattr(ne, "_BASE_COLUMNS", {})
    calls = {"full": 0}
    full = ne.NewtonEulerModel.full

    def counted(self, *args):  # noqa: ANN001, ANN002, ANN202
        calls["full"] += 1
        return full(self, *args)

    monkeypatch.setattr(ne.NewtonEulerModel, "full", counted)
    iiwa = RobotModel(RobotConfig(**ARM_CONFIGS["iiwa14"]))
    assert calls["full"] > 0 and len(ne._BASE_COLUMNS) == 1
    calls["full"] = 0
    heavier = RobotModel(RobotConfig(**{**ARM_CONFIGS["iiwa14"], "mass_scale": 1.1}))
    assert calls["full"] == 0 and len(ne._BASE_COLUMNS) == 1  # hit
    assert not np.array_equal(heavier.theta_true, iiwa.theta_true)
    reg = heavier.regressor
    assert isinstance(reg, NewtonEulerRegressor)
    monkeypatch.setattr(ne, "_BASE_COLUMNS", {})
    fresh = ne.build(reg.model, reg.gravity)  # (no entry: computed again)
    assert calls["full"] > 0
    np.testing.assert_array_equal(fresh.columns, reg.data.columns)
    np.testing.assert_array_equal(fresh.theta_true, heavier.theta_true)
    assert fresh.names == reg.data.names
    calls["full"] = 0
    RobotModel(RobotConfig(**ARM_CONFIGS["ur5e"]))  # another arm: its own entry
    assert calls["full"] > 0 and len(ne._BASE_COLUMNS) == 2
    calls["full"] = 0
    ne.build(reg.model, 0.5 * reg.gravity)  # other gravity: its own entry
    assert calls["full"] > 0 and len(ne._BASE_COLUMNS) == 3
    monkeypatch.setattr(ne, "BASE_COLUMNS_MAX", 3)
    ne.build(reg.model, 0.25 * reg.gravity)  # bounded: the oldest goes
    assert len(ne._BASE_COLUMNS) == 3


def test_the_cache_of_parsed_scenario_texts_copies_each_out(monkeypatch):
    """The parsed scenario text kept in memory is copied out: overrides applied to one load
    never reach the next, and the next load of the same text gives what a first parse does."""
    from satfault_drake import files

    monkeypatch.setattr(files, "_PARSED", {})
    path = scenario_path("iiwa14_proposed_sat_fault")
    first = load_scenario(path, overrides={"actuator.u_max[0]": 50.0, "robot.mass_scale": 1.1})
    assert len(files._PARSED) == 1
    again = load_scenario(path)
    monkeypatch.setattr(files, "_PARSED", {})
    fresh = load_scenario(path)
    assert first.actuator.u_max[0] == 50.0 and again.actuator.u_max[0] != 50.0
    assert dump_scenario(again) == dump_scenario(fresh)  # (Drake's configs have no ==)


def test_the_desired_joint_path_cache_is_keyed_by_the_kinematics_and_the_trajectory(
    monkeypatch,
):
    """A second point with other numbers (ū, masses) reuses the path found by inverse
    kinematics, equal to one found afresh; another duration or another start does not."""
    monkeypatch.setattr(checks, "_PATHS", {})
    found = []
    find = checks._find_path

    def counted(scenario, robot):  # noqa: ANN001, ANN202
        found.append(scenario.duration)
        return find(scenario, robot)

    monkeypatch.setattr(checks, "_find_path", counted)
    path = scenario_path("iiwa14_proposed_sat_fault")
    first = load_scenario(path, overrides={"duration": 2.0})
    other = load_scenario(
        path, overrides={"duration": 2.0, "robot.mass_scale": 1.2, "actuator.u_max[0]": 60.0}
    )
    a = checks.desired_joint_path(first, RobotModel(first.robot))
    b = checks.desired_joint_path(other, RobotModel(other.robot))
    assert found == [2.0]  # hit
    fresh = find(other, RobotModel(other.robot))
    for x, y in ((a, fresh), (b, fresh)):
        np.testing.assert_array_equal(x.q, y.q)
        np.testing.assert_array_equal(x.residual, y.residual)
    b.q[:] = np.nan  # a copy: the kept path is untouched
    assert np.isfinite(checks.desired_joint_path(first, RobotModel(first.robot)).q).all()
    longer = load_scenario(path, overrides={"duration": 3.0})
    checks.desired_joint_path(longer, RobotModel(longer.robot))
    moved = load_scenario(path, overrides={"duration": 2.0, "initial.q[0]": 0.1})
    checks.desired_joint_path(moved, RobotModel(moved.robot))
    assert found == [2.0, 3.0, 2.0] and len(checks._PATHS) == 3
