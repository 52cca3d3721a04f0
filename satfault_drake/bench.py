"""Measurements of the tool itself: speed (``satfault bench``) and memory over many diagrams.

Speed. For each paper scenario the benchmark times the Drake diagram's simulation (median of
``repeats`` runs; the diagram build and the imports are timed apart) and the project's own
numpy/scipy loop (:mod:`satfault_drake.reference_sim`, ``solve_ivp``) on the same work at the
same accuracy. Accuracy is max |Δq| over the run against a tight-tolerance reference
(DOP853, rtol 1e-11, atol 1e-13); the scipy side takes the loosest RK45 tolerance of a ladder
that is at least as accurate as the Drake run, so the ratio compares equal work. Both sides run
in the same process, one after the other, so the ratio holds on a loaded machine. It also
counts the Python callbacks the blocks make per derivative evaluation, the cost that bounds the
Drake side (``callbacks_per_evaluation``).

Memory. pydrake 1.51 never frees a diagram that holds a LeafSystem written in Python (Drake
issues #22515 and #23161: the keep-alive links between a builder, its Python systems and their
callbacks form a cycle Python's collector cannot see). With the ``python`` backend every block
is one, so each diagram built stays in memory for the life of the process (1.9 MB for the
two-link arm). The ``symbolic`` backend (the default) has no Python system, and its diagrams
are freed but for a small remainder inside Drake (0.12 MB per diagram, about what a diagram of
a bare MultibodyPlant and SceneGraph leaves). The ``compiled`` backend's one Python system (the
compiled function's caller) keeps its diagram too: 0.86 MB for the two-link arm, the
diagram without the blocks' Python objects. :func:`memory_growth` measures it; the test holds
each backend to ``DIAGRAM_MEMORY_BOUND_MB``.
"""

from __future__ import annotations

import gc
import json
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace as dc_replace
from pathlib import Path
from typing import Any

import numpy as np

from satfault_drake.files import write_atomic

# Measured per built-and-run two-link diagram (pydrake 1.51.1, Python 3.11): python backend
# 1.8-1.9 MB, symbolic 0.12 MB, compiled 0.86 MB (fused 0.15). The bounds leave room for
# allocator noise, not for a second leak of the same size.
DIAGRAM_MEMORY_BOUND_MB = {"python": 2.5, "symbolic": 0.25, "compiled": 1.2}


def rss_mb() -> float:
    """This process's resident memory [MB] (Linux /proc)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def memory_growth(
    scenario_file: str | Path,
    *,
    count: int = 200,
    warmup: int = 10,
    duration: float = 0.01,
    backend: str = "symbolic",
) -> dict[str, Any]:
    """Builds and runs ``count`` diagrams of a scenario in this process; the memory it took.

    Each diagram is built from scratch (``build_diagram``) and run for ``duration`` seconds
    (logged at the scenario's period, or once over a shorter run), after ``warmup`` runs that
    load the libraries and fill the caches.
    """
    from satfault_drake.diagram import build_diagram
    from satfault_drake.scenario import load_scenario
    from satfault_drake.simulate import run_simulation

    log_period = load_scenario(scenario_file, overrides={"backend": backend}).log_period
    scenario = load_scenario(
        scenario_file,
        overrides={
            "duration": duration,
            "log_period": min(log_period, duration),
            "backend": backend,
        },
    )

    def once() -> None:
        run_simulation(scenario, built=build_diagram(scenario), warnings=[])

    for _ in range(warmup):
        once()
    gc.collect()
    start_mb = rss_mb()
    start = time.perf_counter()
    samples = []
    for k in range(count):
        once()
        if (k + 1) % max(1, count // 10) == 0:
            gc.collect()
            samples.append(rss_mb())
    gc.collect()
    end_mb = rss_mb()
    return {
        "backend": backend,
        "count": count,
        "start_mb": start_mb,
        "end_mb": end_mb,
        "growth_mb": end_mb - start_mb,
        "per_diagram_mb": (end_mb - start_mb) / count,
        "samples_mb": samples,
        "wall_s": time.perf_counter() - start,
    }


# ---- speed ------------------------------------------------------------------------------------

PAPER_SCENARIOS = (
    "fig3_proposed_sat_fault",
    "ideal",
    "proposed_no_saturation",
    "fig1_law6_saturation",
    "fig3_proposed_sat_fault_1khz",
)
# `satfault bench` with no scenario: the quick benchmark, a few minutes at most. The paper
# scenarios but law (6) (its 30 s run alone takes over a minute, and is stiff), 5 s of each,
# 3 repeats; `--full` is the five paper scenarios as their files give them, 5 repeats.
QUICK_SCENARIOS = tuple(n for n in PAPER_SCENARIOS if n != "fig1_law6_saturation")
QUICK_OVERRIDES: dict[str, Any] = {"duration": 5.0}
QUICK_REPEATS = 3
FULL_REPEATS = 5
# The scipy side's tolerance ladder (rtol; atol = rtol / 100), loosest first.
SCIPY_RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
TIGHT = {"method": "DOP853", "rtol": 1e-11, "atol": 1e-13}
# Rows added to a paper scenario's own when the benchmark runs with no scenario given: the
# fused and compiled backends, and the 1 kHz run with the plant discrete at the controller's
# period. The compiled rows are left out (said on stderr) on a machine with no C compiler.
VARIANTS: dict[str, tuple[dict[str, Any], ...]] = {
    "fig3_proposed_sat_fault": ({"backend": "fused"}, {"backend": "compiled"}),
    "fig1_law6_saturation": ({"backend": "fused"}, {"backend": "compiled"}),
    "fig3_proposed_sat_fault_1khz": (
        {"backend": "fused"},
        {"backend": "fused", "robot.plant_time_step": 0.001},
        {"backend": "compiled", "robot.plant_time_step": 0.001},
    ),
}
# The project's speed targets (must, aim): ratio Drake/scipy for the proposed continuous run,
# law (6) wall time [s], real-time factor of the sampled run, build time [s].
TARGETS = {
    "proposed_ratio": (1.0, 0.5),
    "law6_wall_s": (20.0, 5.0),
    "sampled_realtime_factor": (20.0, 50.0),
    "build_s": (0.5, 0.5),
}
# The target a row is held to besides the build time and the sampled runs' real-time factor,
# by its law and time model.
ROW_TARGETS = {("proposed", "continuous"): "proposed_ratio", ("aux", "continuous"): "law6_wall_s"}


def import_seconds() -> float:
    """Wall time of importing the package's simulation modules (pydrake with them), fresh."""
    code = (
        "import time; t = time.perf_counter(); import satfault_drake.diagram, "
        "satfault_drake.simulate; print(time.perf_counter() - t)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


def count_callbacks(scenario: Any, duration: float = 0.2) -> dict[str, float]:
    """Python calls Drake makes into the blocks per derivative evaluation, over a short run."""
    from satfault_drake.diagram import build_diagram
    from satfault_drake.simulate import run_simulation

    short = _with(scenario, duration=duration)
    built = build_diagram(short)
    systems_dir = str(Path(__file__).resolve().parent / "systems")
    counts = {"calls": 0}
    c_callers: list[Any] = []  # the Python frames now inside a call into C++ (Drake)

    def profile(frame: Any, event: str, arg: Any) -> None:
        if event == "c_call":
            c_callers.append(frame)
        elif event in ("c_return", "c_exception"):
            if c_callers:
                c_callers.pop()
        elif event == "call" and frame.f_code.co_filename.startswith(systems_dir):
            # Entered from C++: its Python caller is the frame that made the pending C call.
            if c_callers and c_callers[-1] is frame.f_back:
                counts["calls"] += 1

    simulate_module = sys.modules[run_simulation.__module__]
    collect_log = simulate_module.collect_log

    def collect_unprofiled(*args: Any) -> Any:  # the run's calls, not the log's collection
        sys.setprofile(None)
        try:
            return collect_log(*args)
        finally:
            sys.setprofile(profile)

    simulate_module.collect_log = collect_unprofiled
    sys.setprofile(profile)
    try:
        result = run_simulation(short, built=built, warnings=[])
    finally:
        sys.setprofile(None)
        simulate_module.collect_log = collect_log
    stats = result.summary["stats"]
    evaluations = max(1, stats["num_derivative_evaluations"] or 0)
    updates = max(1, stats["num_discrete_updates"] or 0)
    return {
        "callback_run_s": duration,
        "callback_run_python_callbacks": counts["calls"],
        "callback_run_derivative_evaluations": stats["num_derivative_evaluations"],
        "callback_run_discrete_updates": stats["num_discrete_updates"],
        "callbacks_per_evaluation": counts["calls"] / evaluations,
        "callbacks_per_discrete_update": counts["calls"] / updates,
    }


def _with(scenario: Any, **fields: Any) -> Any:
    import copy

    out = copy.deepcopy(scenario)
    for key, value in fields.items():
        setattr(out, key, value)
    return out


def _max_dq(q: np.ndarray, q_ref: np.ndarray) -> float:
    m = min(len(q), len(q_ref))
    return float(np.abs(q[:m] - q_ref[:m]).max())


def bench_scenario(
    scenario: Any,
    *,
    repeats: int = 5,
    scipy: bool = True,
    progress: Any = None,
    variant: dict[str, Any] | None = None,
    tight_cache: dict[tuple[str, float], Any] | None = None,
) -> dict[str, Any]:
    """One row of the benchmark table (see the module docstring). ``variant``: the fields
    the row overrides (its label); ``tight_cache``: tight references by (name, duration),
    shared by the rows of one scenario."""
    from satfault_drake.diagram import build_diagram
    from satfault_drake.reference_sim import simulate_reference
    from satfault_drake.simulate import run_simulation

    say = progress or (lambda message: None)
    row: dict[str, Any] = {
        "scenario": scenario.name,
        "law": scenario.controller.law,
        "time_model": scenario.time_model.kind,
        "backend": scenario.backend,
        "duration": scenario.duration,
        "integrator": scenario.simulator.integration_scheme,
        "accuracy": scenario.simulator.accuracy,
        "variant": dict(variant or {}),
        "plant_time_step": scenario.robot.plant_time_step,
    }
    builds, walls, result = [], [], None
    for k in range(repeats):
        say(f"{scenario.name}: Drake run {k + 1}/{repeats}")
        built = build_diagram(scenario)
        builds.append(built.build_s)
        result = run_simulation(scenario, built=built, warnings=[])
        walls.append(result.summary["wall_s"])
    assert result is not None
    stats = result.summary["stats"]
    row.update(
        status=result.summary["status"],
        drake_wall_s=statistics.median(walls),
        drake_wall_runs_s=walls,
        build_s=statistics.median(builds),
        realtime_factor=scenario.duration / statistics.median(walls),
        derivative_evaluations=stats["num_derivative_evaluations"],
        steps=stats["num_steps_taken"],
        discrete_updates=stats["num_discrete_updates"],
        us_per_evaluation=(
            1e6 * statistics.median(walls) / stats["num_derivative_evaluations"]
            if stats["num_derivative_evaluations"]
            else None  # nothing integrated (a discrete plant)
        ),
    )
    say(f"{scenario.name}: counting Python callbacks")
    row.update(count_callbacks(scenario))
    if scenario.time_model.kind != "continuous" and scenario.robot.plant_time_step > 0:
        say(f"{scenario.name}: the same run with a continuous plant")  # the error it costs
        continuous = _with(scenario, robot=dc_replace(scenario.robot, plant_time_step=0.0))
        other = run_simulation(continuous, built=build_diagram(continuous), warnings=[])
        row["max_dq_vs_continuous_plant"] = _max_dq(result.log["q"], other.log["q"])
    if scenario.time_model.kind != "continuous" or not scipy:
        row["scipy"] = None  # the reference loop is continuous-time only
        return row

    key = (scenario.name, float(scenario.duration))
    if tight_cache is not None and key in tight_cache:
        tight = tight_cache[key]
    else:
        say(f"{scenario.name}: tight reference")
        tight = simulate_reference(scenario, **TIGHT)
        if tight_cache is not None:
            tight_cache[key] = tight
    row["drake_max_dq"] = _max_dq(result.log["q"], tight["q"])
    chosen = None
    for rtol in SCIPY_RTOLS:
        say(f"{scenario.name}: scipy RK45 rtol {rtol:g}")
        start = time.perf_counter()
        try:
            ref = simulate_reference(scenario, method="RK45", rtol=rtol, atol=rtol / 100)
        except RuntimeError:
            continue
        wall = time.perf_counter() - start
        err = _max_dq(ref["q"], tight["q"])
        if err <= row["drake_max_dq"]:
            chosen = (rtol, err, wall, int(ref["nfev"]))
            break
    if chosen is None:
        row["scipy"] = {"reached": False, "note": "no rung of the ladder is as accurate"}
        return row
    rtol, err, wall, nfev = chosen
    scipy_walls = [wall]
    for _ in range(repeats - 1):
        start = time.perf_counter()
        simulate_reference(scenario, method="RK45", rtol=rtol, atol=rtol / 100)
        scipy_walls.append(time.perf_counter() - start)
    scipy_wall = statistics.median(scipy_walls)
    row["scipy"] = {
        "reached": True,
        "method": "RK45",
        "rtol": rtol,
        "atol": rtol / 100,
        "max_dq": err,
        "wall_s": scipy_wall,
        "wall_runs_s": scipy_walls,
        "evaluations": nfev,
        "us_per_evaluation": 1e6 * scipy_wall / max(1, nfev),
    }
    row["ratio_drake_over_scipy"] = row["drake_wall_s"] / scipy_wall
    return row


def run_bench(
    scenario_files: list[Path],
    *,
    repeats: int = 5,
    overrides: dict[str, Any] | None = None,
    scipy: bool = True,
    progress: Any = None,
    variants: dict[str, tuple[dict[str, Any], ...]] | None = None,
) -> dict[str, Any]:
    """The benchmark over scenario files: rows, import time, target verdicts. ``variants``:
    by file stem, the extra rows of a scenario (fields each overrides, e.g. VARIANTS)."""
    from satfault_drake.scenario import load_scenario
    from satfault_drake.systems.backends import BACKENDS

    rows: list[dict[str, Any]] = []
    tight: dict[tuple[str, float], Any] = {}
    for path in scenario_files:
        for variant in ({}, *(variants or {}).get(Path(path).stem, ())):
            if "backend" in variant and not BACKENDS[variant["backend"]].available():
                print(f"bench: {Path(path).stem} {variant}: left out, "
                      f"{BACKENDS[variant['backend']].refusal}", file=sys.stderr)  # fmt: skip
                continue
            scenario = load_scenario(path, overrides={**(overrides or {}), **variant})
            rows.append(
                bench_scenario(
                    scenario,
                    repeats=repeats,
                    scipy=scipy,
                    progress=progress,
                    variant=variant,
                    tight_cache=tight,
                )  # fmt: skip
            )
    return {
        "repeats": repeats,
        "overrides": overrides or {},
        "import_s": import_seconds(),
        "rows": rows,
        "targets": _verdicts(rows),
        "machine": machine(),
    }


def _verdicts(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for row in rows:
        name, kind = _label(row), row["time_model"]
        target = ROW_TARGETS.get((row["law"], kind))
        if target == "proposed_ratio" and row.get("ratio_drake_over_scipy"):
            out.append(_verdict(name, "Drake/scipy wall", row["ratio_drake_over_scipy"],
                                "<=", TARGETS["proposed_ratio"]))  # fmt: skip
        if target == "law6_wall_s":
            out.append(_verdict(name, "wall [s]", row["drake_wall_s"], "<=",
                                TARGETS["law6_wall_s"]))  # fmt: skip
        if kind == "sampled":
            out.append(_verdict(name, "real-time factor", row["realtime_factor"], ">=",
                                TARGETS["sampled_realtime_factor"]))  # fmt: skip
        out.append(_verdict(name, "build [s]", row["build_s"], "<=", TARGETS["build_s"]))
    return out


def _verdict(
    name: str, what: str, value: float, op: str, targets: tuple[float, float]
) -> dict[str, Any]:
    def holds(target: float) -> bool:
        return value <= target if op == "<=" else value >= target

    must, aim = targets
    return {"scenario": name, "measure": what, "value": value, "must": f"{op} {must:g}",
            "aim": f"{op} {aim:g}", "met": holds(must), "aim_met": holds(aim)}  # fmt: skip


def _label(row: dict[str, Any]) -> str:
    """A row's scenario and the fields its variant overrides."""
    from satfault_drake.scenario import Scenario

    variant = row.get("variant") or {}
    if not variant:  # the fields a --set gave, as far as the row records them
        if row.get("backend", Scenario.backend) != Scenario.backend:  # (not the default)
            variant = {"backend": row["backend"]}
        if row.get("plant_time_step"):
            variant = {**variant, "plant_time_step": row["plant_time_step"]}
    fields = ", ".join(f"{k.split('.')[-1]}={v}" for k, v in variant.items())
    return row["scenario"] + (f" ({fields})" if fields else "")


def machine() -> dict[str, Any]:
    """The machine a report was measured on: date, CPUs, load, Python, platform."""
    import datetime
    import os
    import platform

    return {
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "cpus": os.cpu_count(),
        "load_average": list(os.getloadavg()),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def format_table(report: dict[str, Any]) -> str:
    """The benchmark as a Markdown table, with the targets under it."""
    lines = [
        f"imports {report['import_s']:.2f} s; median of {report['repeats']} runs; load "
        f"{', '.join(f'{x:.1f}' for x in report['machine']['load_average'])} on "
        f"{report['machine']['cpus']} cpus",
        "",
        "| scenario | Drake wall [s] | build [s] | evals | µs/eval | callbacks/eval | "
        "Drake max\\|Δq\\| | scipy RK45 rtol | scipy max\\|Δq\\| | scipy wall [s] | Drake/scipy | "
        "real-time factor |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        sc = r.get("scipy") or {}
        per_eval = (
            f"{r['callbacks_per_evaluation']:.1f}"
            if r["time_model"] == "continuous"
            else f"{r['callbacks_per_discrete_update']:.1f}/update"
        )
        name = _label(r)
        lines.append(
            f"| {name} | {r['drake_wall_s']:.2f} | {r['build_s']:.3f} | "
            f"{r['derivative_evaluations']} | "
            + (f"{r['us_per_evaluation']:.0f}" if r["derivative_evaluations"] else "—")
            + f" | {per_eval} | "
            + (f"{r['drake_max_dq']:.2e} | " if "drake_max_dq" in r else "— | ")
            + (
                f"{sc['rtol']:g} | {sc['max_dq']:.2e} | {sc['wall_s']:.2f} | "
                f"{r['ratio_drake_over_scipy']:.2f} | "
                if sc.get("reached")
                else "— | — | — | — | "
            )
            + f"{r['realtime_factor']:.2f} |"
        )
    for r in report["rows"]:
        if "max_dq_vs_continuous_plant" in r:
            lines.append(
                f"\n{_label(r)}: max\\|Δq\\| against the same run with a continuous plant "
                f"{r['max_dq_vs_continuous_plant']:.2e} rad"
            )
    lines += [
        "",
        "| target | scenario | measured | must | met | aim | met |",
        "|---|---|---|---|---|---|---|",
    ]
    for v in report["targets"]:
        lines.append(
            f"| {v['measure']} | {v['scenario']} | {v['value']:.3g} | {v['must']} | "
            f"{'met' if v['met'] else 'not yet'} | {v['aim']} | "
            f"{'met' if v['aim_met'] else 'not yet'} |"
        )
    return "\n".join(lines)


def write_report(report: dict[str, Any], path: Path) -> None:
    """Writes the report as JSON (atomic: a temporary file renamed into place)."""
    write_atomic(path, json.dumps(report, indent=2) + "\n")


# --------------------------------------------------------------------------------------------
# Cost against the arm's size (README, "Bringing your own arm").

# The proposed-law scenarios of the arms of 2, 3, 6 and 7 joints.
ARM_SCENARIOS = (
    "fig3_proposed_sat_fault",
    "touch_proposed_sat_fault",
    "three_link_proposed_sat_fault",
    "ur5e_proposed_sat_fault",
    "iiwa14_proposed_sat_fault",
)


# The backends of the cost table: the Python blocks (numpy), the composed C++ blocks (the
# default), the compiled loop (left out, said on stderr, without a C compiler).
ARM_BACKENDS = ("python", "symbolic", "compiled")


def arm_cost_row(
    scenario: Any, *, evaluations: int = 2000, run: bool = True, repeats: int = 1
) -> dict[str, Any]:
    """n, w, the regressor's cold build [s], µs per Y call, and (``run``) a run's cost, on
    ``scenario.backend``.

    The cold build (the RobotModel: URDF, plant, regressor; imports apart) is timed in a fresh
    regressor cache (the symbolic regressor of an arm of up
    to three joints is otherwise read from disk). µs per Y is the best of 3 × ``evaluations``
    calls of the backend's regressor at one random state: ``RobotModel.Y`` (numbers, what
    ``backend: python`` calls), the regressor block's C++ systems (``symbolic``), or its
    expressions compiled to one C function (``compiled``, :func:`compiled_regressor`). With
    ``backend: compiled`` the diagram's build is timed twice in a fresh cache folder: cold
    (code generation and compile) and again with the library on disk (a new process's).
    µs per derivative evaluation is the run's wall time over its derivative evaluations
    (integrator and loggers included, as in the bench table), the median of ``repeats`` runs.
    """
    import os
    import tempfile

    import satfault_drake.rnea_regressor  # noqa: F401  (its imports, scipy, timed apart)
    import satfault_drake.urdf_regressor as urdf_regressor
    from satfault_drake.diagram import build_diagram
    from satfault_drake.robot import RobotModel
    from satfault_drake.simulate import run_simulation
    from satfault_drake.systems import compiled
    from satfault_drake.systems.backends import BACKENDS

    builds: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as cache:
        before = os.environ.get("SATFAULT_CACHE_DIR")
        os.environ["SATFAULT_CACHE_DIR"] = cache
        urdf_regressor.clear_memory_cache()
        try:
            start = time.perf_counter()
            robot = RobotModel(scenario.robot)
            build_s = time.perf_counter() - start
            if BACKENDS[scenario.backend].compiles:
                for kind in ("cold", "cached"):
                    compiled._LIBRARIES.clear()  # (a new process: the disk cache only)
                    start = time.perf_counter()
                    build_diagram(scenario, RobotModel(scenario.robot))
                    builds[kind] = time.perf_counter() - start
        finally:
            urdf_regressor.clear_memory_cache()
            if before is None:
                del os.environ["SATFAULT_CACHE_DIR"]
            else:
                os.environ["SATFAULT_CACHE_DIR"] = before
    rng = np.random.default_rng(0)
    q, v, b, a = rng.normal(size=(4, robot.n))
    call = _regressor_call(robot, scenario.backend)
    per_call = []
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(evaluations):
            call(q, v, b, a)
        per_call.append((time.perf_counter() - start) / evaluations)
    row: dict[str, Any] = {
        "scenario": scenario.name,
        "n": robot.n,
        "w": robot.w,
        "regressor": type(robot.regressor).__name__,
        "backend": scenario.backend,
        "cold_build_s": build_s,
        "us_per_Y": 1e6 * min(per_call),
    }
    if builds:
        row.update(diagram_cold_build_s=builds["cold"], diagram_cached_build_s=builds["cached"])
    if run:
        results = [run_simulation(scenario).summary for _ in range(max(1, repeats))]
        s = sorted(results, key=lambda r: r["wall_s"])[len(results) // 2]  # the median
        evals = s["stats"]["num_derivative_evaluations"]
        row.update(
            duration=scenario.duration,
            status=s["status"],
            repeats=len(results),
            wall_s=s["wall_s"],
            wall_s_all=[r["wall_s"] for r in results],
            realtime_factor=s["realtime_factor"],
            derivative_evaluations=evals,
            us_per_derivative=1e6 * s["wall_s"] / max(evals, 1),
            mean_e_tail=s["metrics"]["mean_e_tail"],
        )
    return row


def _regressor_call(robot: Any, backend: str) -> Callable[..., Any]:
    """Y(q, v, b, a) as the backend computes it (see :func:`arm_cost_row`): numbers (a
    backend not of expressions), compiled C (one that compiles) or C++ systems."""
    from satfault_drake.systems.backends import BACKENDS

    kind = BACKENDS[backend].resolve()[0]
    if kind.expressions and not kind.compiles:
        from satfault_drake.systems import regressor
        from satfault_drake.systems.block import Setup
        from satfault_drake.systems.symbolic import symbolic_system

        diagram = symbolic_system(regressor.declare(Setup.of(robot)), continuous=False)
        context = diagram.CreateDefaultContext()
        ports = [diagram.GetInputPort(k) for k in ("state", "qr_dot", "qr_ddot")]
        out = diagram.GetOutputPort("Y")

        def cpp(q: np.ndarray, v: np.ndarray, b: np.ndarray, a: np.ndarray) -> np.ndarray:
            for port, value in zip(ports, (np.concatenate([q, v]), b, a), strict=True):
                port.FixValue(context, value)
            return out.Eval(context)

        return cpp
    if kind.compiles:
        kernel, m, p = compiled_regressor(robot)
        u, y = np.zeros(m), np.zeros(p)
        n = robot.n

        def machine(q: np.ndarray, v: np.ndarray, b: np.ndarray, a: np.ndarray) -> np.ndarray:
            u[:n], u[n : 2 * n], u[2 * n : 3 * n], u[3 * n :] = q, v, b, a
            kernel(u, 0.0, y)
            return y

        return machine
    return robot.Y


def compiled_regressor(robot: Any) -> tuple[Callable[..., Any], int, int]:
    """The regressor block's expressions (staged: each stage once) as one compiled C
    function ``f(u, t, y)``, u = (q, q̇, q̇r, q̈r), y = Y row-major; with its sizes."""
    import pydrake.symbolic as sym

    from satfault_drake.ops import StagedOps, as_expression, expressions
    from satfault_drake.systems import compiled, regressor
    from satfault_drake.systems.block import Setup

    block = regressor.declare(Setup.of(robot))
    n = robot.n
    ops = StagedOps("Y")
    state, b, a = (sym.MakeVectorVariable(size, k) for k, size in block.inputs.items())
    with np.errstate(all="ignore"):
        u = {"state": expressions(state), "qr_dot": expressions(b), "qr_ddot": expressions(a)}
        Y = block.equation(ops, u, None, None)[0]["Y"]
    inputs = [*state, *b, *a]
    levels = [list(zip(variables, values, strict=True)) for variables, values in ops.stages]
    outputs = [as_expression(e) for e in np.asarray(Y).ravel()]
    source = compiled.c_source(inputs, sym.Variable("t"), levels, outputs, "regressor_y")
    library = compiled.compile_library(source, [("regressor_y", 4 * n, len(outputs))])
    y = compiled.kernel(library, "regressor_y", 4 * n, len(outputs), source.constants)
    return y, 4 * n, len(outputs)


def arm_cost_table(
    diagrams: Path,
    *,
    run: bool = True,
    overrides: dict[str, Any] | None = None,
    progress: Callable[[str], None] | None = None,
    backends: tuple[str, ...] = ARM_BACKENDS,
    repeats: int = 1,
    scenarios: tuple[str, ...] = ARM_SCENARIOS,
) -> list[dict[str, Any]]:
    """:func:`arm_cost_row` of each of ``scenarios`` (:data:`ARM_SCENARIOS`) in the folder
    ``diagrams`` on each of ``backends``, with ``overrides`` (``--set``) applied to each
    scenario; ``repeats`` runs per row (the median kept)."""
    from satfault_drake.scenario import load_scenario

    rows = []
    for name in scenarios:
        for backend in backends:
            if progress is not None:
                what = "run" if run else "regressor calls"
                progress(f"{name} ({backend}): build and {what}")
            over = {**(overrides or {}), "backend": backend}
            scenario = load_scenario(diagrams / f"{name}.yaml", overrides=over)
            rows.append(arm_cost_row(scenario, run=run, repeats=repeats))
    return rows


def format_arm_cost_table(rows: list[dict[str, Any]]) -> str:
    """The cost rows as the README's Markdown table."""
    lines = [
        "| scenario | n | w | regressor | backend | cold build [s] | diagram build cold / "
        "cached [s] | µs per Y | evaluations | µs per derivative | simulated [s] | run wall [s] "
        "| real-time factor |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        run = (
            f"{r['derivative_evaluations']} | {r['us_per_derivative']:.0f} | "
            f"{r['duration']:g} | {r['wall_s']:.1f} | {r['realtime_factor']:.2f}"
            if "wall_s" in r
            else "— | — | — | — | —"
        )
        diagram = (
            f"{r['diagram_cold_build_s']:.1f} / {r['diagram_cached_build_s']:.1f}"
            if "diagram_cold_build_s" in r
            else "—"
        )
        lines.append(
            f"| {r['scenario']} | {r['n']} | {r['w']} | {r['regressor']} | {r['backend']} | "
            f"{r['cold_build_s']:.3f} | {diagram} | {r['us_per_Y']:.1f} | {run} |"
        )
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# A Monte Carlo study of the 7-joint arm (satfault bench --arms --monte-carlo N): N random
# points of its proposed run, measured on the compiled backend with 2 worker processes, and
# the 1,000-point study projected from them.

MONTE_CARLO_SCENARIO = "iiwa14_proposed_sat_fault"
MONTE_CARLO_POINTS = 1000  # the study the measured points are projected to
MONTE_CARLO_DURATION_S = 10.0  # simulated, each point
MONTE_CARLO_WORKERS = 2
# The study's targets [s] (must, aim): 30 and 10 minutes.
MONTE_CARLO_TARGETS_S = (1800.0, 600.0)
# The uncertain numbers of a point: ū and the arm's masses scaled, δ and the fault's onset
# drawn, uniformly within these bounds.
MONTE_CARLO_RANGES = {
    "u_max_scale": (0.8, 1.2),  # each joint's ū, times the scenario's
    "delta": (0.0, 0.4),  # each joint's
    "mass_scale": (0.8, 1.2),  # robot.mass_scale: the plant's masses, not the model's
    "fault_onset": (0.5, 5.0),  # [s]
}


def monte_carlo_points(
    u_max: list[float], count: int, seed: int = 0, duration: float = MONTE_CARLO_DURATION_S
) -> list[dict[str, Any]]:
    """``count`` random points (``--set`` overrides) of the study: each joint's ū times a
    factor, each joint's δ, robot.mass_scale and the fault's onset drawn uniformly within
    :data:`MONTE_CARLO_RANGES`, ``duration`` simulated.

    Args:
        u_max: the scenario's ū, per joint.
        count: how many points.
        seed: the random generator's seed (the same points for the same seed).
        duration: the simulated time of each point [s].

    Returns:
        The points, each a dict of dotted fields and values.
    """
    rng = np.random.default_rng(seed)
    ranges, n = MONTE_CARLO_RANGES, len(u_max)
    points = []
    for _ in range(count):
        scale = rng.uniform(*ranges["u_max_scale"], n)
        points.append(
            {
                "actuator.u_max": [float(u * s) for u, s in zip(u_max, scale, strict=True)],
                "actuator.delta": [float(d) for d in rng.uniform(*ranges["delta"], n)],
                "robot.mass_scale": float(rng.uniform(*ranges["mass_scale"])),
                "actuator.fault_onset": float(rng.uniform(*ranges["fault_onset"])),
                "duration": duration,
            }
        )
    return points


def _monte_carlo_point(job: tuple[str, dict[str, Any]]) -> dict[str, Any]:
    """One point of the study in a worker process: its scenario loaded, built and run (the
    pre-run checks included, as a sweep runs it); its status, wall times and evaluations."""
    from satfault_drake.scenario import load_scenario
    from satfault_drake.simulate import run_simulation

    path, overrides = job
    start = time.perf_counter()
    summary = run_simulation(load_scenario(path, overrides=overrides)).summary
    return {
        "status": summary["status"],
        "point_wall_s": time.perf_counter() - start,
        "run_wall_s": summary["wall_s"],
        "derivative_evaluations": summary["stats"]["num_derivative_evaluations"],
    }


def monte_carlo_row(
    diagrams: Path,
    *,
    count: int = 20,
    workers: int = MONTE_CARLO_WORKERS,
    backend: str = "compiled",
    seed: int = 0,
    duration: float = MONTE_CARLO_DURATION_S,
    points: int = MONTE_CARLO_POINTS,
) -> dict[str, Any]:
    """``count`` random points (:func:`monte_carlo_points`) of the 7-joint arm's proposed run,
    ``duration`` each, on ``backend``, run by ``workers`` worker processes (started fresh,
    their start-up in the measured time), and the study of ``points`` projected from them.

    The points share one compiled library (the numbers are its parameters,
    :mod:`satfault_drake.systems.compiled`): it is compiled once, cold, in a fresh cache
    folder, before the workers start (``cold_build_s``, a build of the first point's diagram),
    and the workers read it from the disk. The projection is that build plus the points'
    wall time times ``points / count``.

    Args:
        diagrams: the folder of the scenario files.
        count: the points measured.
        workers: the worker processes.
        backend: the points' backend.
        seed: the points' random seed.
        duration: the simulated time of each point [s].
        points: the study's size the measured points are projected to.

    Returns:
        The row: the measured points' wall time, statuses, µs per evaluation, and the
        projected study's wall time against :data:`MONTE_CARLO_TARGETS_S`.
    """
    import multiprocessing
    import os
    import tempfile
    from concurrent.futures import ProcessPoolExecutor

    import satfault_drake.urdf_regressor as urdf_regressor
    from satfault_drake.diagram import build_diagram
    from satfault_drake.scenario import load_scenario
    from satfault_drake.systems import compiled

    path = str(diagrams / f"{MONTE_CARLO_SCENARIO}.yaml")
    base = load_scenario(path)
    jobs = [
        (path, {**p, "backend": backend})
        for p in monte_carlo_points(list(base.actuator.u_max), count, seed, duration)
    ]
    with tempfile.TemporaryDirectory() as cache:
        before = os.environ.get("SATFAULT_CACHE_DIR")
        os.environ["SATFAULT_CACHE_DIR"] = cache  # (the workers inherit it)
        urdf_regressor.clear_memory_cache()
        compiled._LIBRARIES.clear()
        try:
            start = time.perf_counter()
            build_diagram(load_scenario(path, overrides=jobs[0][1]))
            cold_build_s = time.perf_counter() - start
            start = time.perf_counter()
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
                results = list(pool.map(_monte_carlo_point, jobs))
            wall_s = time.perf_counter() - start
        finally:
            urdf_regressor.clear_memory_cache()
            if before is None:
                del os.environ["SATFAULT_CACHE_DIR"]
            else:
                os.environ["SATFAULT_CACHE_DIR"] = before
    evals = [r["derivative_evaluations"] for r in results]
    runs = [r["run_wall_s"] for r in results]
    statuses: dict[str, int] = {}
    for r in results:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    projected = cold_build_s + wall_s * points / count
    must, aim = MONTE_CARLO_TARGETS_S
    return {
        "scenario": MONTE_CARLO_SCENARIO,
        "backend": backend,
        "workers": workers,
        "duration": duration,
        "seed": seed,
        "ranges": MONTE_CARLO_RANGES,
        "measured_points": count,
        "statuses": statuses,
        "cold_build_s": cold_build_s,
        "measured_wall_s": wall_s,
        "wall_s_per_point": wall_s / count,
        "point_wall_s_median": statistics.median(r["point_wall_s"] for r in results),
        "run_wall_s_median": statistics.median(runs),
        "derivative_evaluations_median": statistics.median(evals),
        "us_per_derivative": 1e6 * sum(runs) / max(sum(evals), 1),
        "projected_points": points,
        "projected_wall_s": projected,
        "projection": f"projected from {count} points: the cold build + their wall time "
        f"× {points}/{count}",
        "target_s": must,
        "aim_s": aim,
        "target_met": projected <= must,
        "aim_met": projected <= aim,
    }


def format_monte_carlo_row(row: dict[str, Any]) -> str:
    """The Monte Carlo row as a line of text."""
    return (
        f"{row['projected_points']}-point Monte Carlo of {row['scenario']} "
        f"({row['duration']:g} s each, {row['backend']}, {row['workers']} workers): "
        f"{row['projected_wall_s'] / 60:.1f} min, {row['projection']} "
        f"({row['measured_wall_s']:.1f} s; cold build {row['cold_build_s']:.1f} s; "
        f"{row['us_per_derivative']:.0f} µs per derivative evaluation, "
        f"{row['derivative_evaluations_median']:.0f} evaluations per point); "
        f"statuses {row['statuses']}; must ≤ {row['target_s'] / 60:g} min: "
        f"{'met' if row['target_met'] else 'NOT met'}, aim ≤ {row['aim_s'] / 60:g} min: "
        f"{'met' if row['aim_met'] else 'not yet'}"
    )
