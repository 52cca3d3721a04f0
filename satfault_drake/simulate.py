"""Runs a scenario: builds its diagram, simulates it, and writes the log and the summary.

The log (``log.npz``, SI units, one row per sample on the scenario's fixed log period) holds
``t`` (N,), ``q`` ``v`` (N,n), ``x`` ``x_d`` ``e`` (N,p), ``s`` (N,n), ``tau_cmd`` (τᵖ)
``tau_applied`` (N,n), ``xi`` (N,n), ``theta_hat`` (N,w), ``delta_hat`` (N,n), ``V`` (N,).
``summary.json`` holds the status, t_end, wall_s (simulation only), build_s, the integrator's
statistics and the tracking metrics. Output goes to a temporary folder renamed into place at
the end, so a folder either holds a complete run or does not exist.
"""

from __future__ import annotations

import dataclasses as dc
import json
import math
import time
from collections.abc import Callable, Sequence
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import EventStatus

from satfault_drake.checks import pre_run_warnings
from satfault_drake.diagram import LOG_SIGNALS, LOG_SIZES, BuiltDiagram, build_diagram
from satfault_drake.files import (
    RUN_FOLDER_FILES,
    ProgressBar,
    RunFolderError,
    atomic_folder,
    check_argument,
    drake_assertion,
    drake_errors,
    is_nonempty_folder,
    read_log,
    read_summary,
    resolve_output,
    run_folder,
    runtime_warnings,
)
from satfault_drake.robot import condition_number
from satfault_drake.scenario import (
    Scenario,
    ScenarioError,
    check_scenario_argument,
    dump_scenario,
    load_scenario,
)
from satfault_drake.systems.block import State
from satfault_drake.systems.fused import INPUTS as FUSED_INPUTS
from satfault_drake.systems.fused import NAME as FUSED_NAME


@dc.dataclass
class RunResult:
    """What a run produced: the log arrays, the summary, and the built diagram."""

    log: dict[str, np.ndarray]
    summary: dict[str, Any]
    built: BuiltDiagram
    out_dir: Path | None = None


# A joint's applied torque within this fraction of ū is at its limit (the actuator's clip
# gives ū exactly; the margin is rounding's).
SATURATED_RTOL = 1e-9


def tail_window(duration: float) -> float:
    """The final window the tracking metrics average over: 10 s, or a third of a shorter run."""
    return min(10.0, duration / 3.0)


# The tracking metrics of a summary, declared next to the function that computes them: each
# name with None for one number, or the size of its list ("n" per joint, "w" per parameter).
METRICS: dict[str, str | None] = {
    "tail_s": None,
    "mean_e_tail": None,
    "max_e_tail": None,
    "mean_s_tail": None,
    "max_s_tail": None,
    "e_growth_tail": None,
    "sat_fraction_tail": None,
    "max_e": None,
    "rms_e": None,
    "final_e": None,
    "max_abs_tau_cmd": "n",
    "max_abs_tau_applied": "n",
    "max_theta_hat_norm": None,
    "final_theta_hat": "w",
    "final_delta_hat": "n",
    "max_xi_norm": None,
}


# Each metric's unit (SI; empty for a dimensionless or mixed one, such as Θ̂'s), for the
# sweep heat map's colour bar.
METRIC_UNITS: dict[str, str] = {
    "tail_s": "s",
    "mean_e_tail": "m",
    "max_e_tail": "m",
    "mean_s_tail": "rad/s",
    "max_s_tail": "rad/s",
    "e_growth_tail": "",
    "sat_fraction_tail": "",
    "max_e": "m",
    "rms_e": "m",
    "final_e": "m",
    "max_abs_tau_cmd": "N·m",
    "max_abs_tau_applied": "N·m",
    "max_theta_hat_norm": "",
    "final_theta_hat": "",
    "final_delta_hat": "",
    "max_xi_norm": "",
}


def metric_columns(n: int, w: int) -> list[str]:
    """The metrics as flat columns (a list metric one per entry: ``max_abs_tau_applied_0``...)."""
    sizes = {"n": n, "w": w}
    out: list[str] = []
    for name, size in METRICS.items():
        out += [name] if size is None else [f"{name}_{j}" for j in range(sizes[size])]
    return out


def metrics(
    log: dict[str, np.ndarray], duration: float, u_max: Sequence[float] | None = None
) -> dict[str, Any]:
    """Tracking metrics of a log (SI units); their names are in METRICS, units in METRIC_UNITS.

    Over the tail window (:func:`tail_window`, back from the log's last time): ``e_growth_tail``
    is mean ‖e‖ over its second half divided by that over its first half (> 1: the error
    grows; NaN with fewer than two samples in a half), ``sat_fraction_tail`` the fraction of its
    samples at which some joint's applied torque is at its limit ±ū (NaN without ``u_max``;
    a joint with ū = inf never is).

    Args:
        log: The run's log (``t``, ``e``, ``s``, ``tau_cmd``, ``tau_applied``, ``theta_hat``,
            ``delta_hat``, ``xi``).
        duration: The scenario's duration [s] (the tail window's length is a function of it).
        u_max: The torque limits ū per joint [N·m], for ``sat_fraction_tail``.

    Returns:
        The metrics by name (empty for an empty log).

    Raises:
        Nothing.
    """
    t = log["t"]
    if t.size == 0:
        return {}
    e = np.linalg.norm(log["e"], axis=1)
    s = np.linalg.norm(log["s"], axis=1)
    tail_s = tail_window(duration)
    tail = t >= t[-1] - tail_s - 1e-9
    e_tail = e[tail]
    half = e_tail.size // 2
    growth = math.nan
    if half >= 2:
        first, second = float(e_tail[:half].mean()), float(e_tail[half:].mean())
        growth = second / first if first > 0 else (math.inf if second > 0 else 1.0)
    saturated = math.nan
    if u_max is not None and len(u_max) == log["tau_applied"].shape[1]:
        limit = np.asarray(u_max, dtype=float)
        at_limit = np.abs(log["tau_applied"][tail]) >= limit * (1.0 - SATURATED_RTOL)
        saturated = float(at_limit.any(axis=1).mean())
    return {
        "tail_s": tail_s,
        "mean_e_tail": float(e[tail].mean()),
        "max_e_tail": float(e[tail].max()),
        "mean_s_tail": float(s[tail].mean()),
        "max_s_tail": float(s[tail].max()),
        "e_growth_tail": growth,
        "sat_fraction_tail": saturated,
        "max_e": float(e.max()),
        "rms_e": float(np.sqrt(np.mean(e**2))),
        "final_e": float(e[-1]),
        "max_abs_tau_cmd": np.abs(log["tau_cmd"]).max(axis=0).tolist(),
        "max_abs_tau_applied": np.abs(log["tau_applied"]).max(axis=0).tolist(),
        "max_theta_hat_norm": float(np.linalg.norm(log["theta_hat"], axis=1).max()),
        "final_theta_hat": log["theta_hat"][-1].tolist(),
        "final_delta_hat": log["delta_hat"][-1].tolist(),
        "max_xi_norm": float(np.linalg.norm(log["xi"], axis=1).max()),
    }


def joint_limit_report(
    log: dict[str, np.ndarray],
    names: list[str],
    lower: np.ndarray,
    upper: np.ndarray,
    enforced: bool = False,
) -> tuple[dict[str, dict[str, Any]], str | None]:
    """Each joint's excursion against its URDF limits, and one warning line if any was passed.

    Per joint name: ``lower``, ``upper`` (None where unlimited), ``min_q``, ``max_q`` over the
    log, ``beyond`` (how far past its nearer limit it went, 0 within them) and ``first_t`` (the
    first time it passed one, None if never).

    Args:
        log: a run's log (``t`` and ``q``).
        names: each joint's name (:meth:`RobotModel.joint_limits`).
        lower: each joint's lower limit, -inf where unlimited.
        upper: each joint's upper limit, inf where unlimited.
        enforced: whether the plant held the joints at their limits (the warning then says
            which reached them).

    Returns:
        The report by joint name, and the warning (None when every joint stayed within).
    """
    t, q = np.asarray(log["t"]), np.asarray(log["q"]).reshape(len(log["t"]), -1)
    report: dict[str, dict[str, Any]] = {}
    passed = []
    for j, name in enumerate(names):
        if t.size == 0:
            break
        lo, hi = float(lower[j]), float(upper[j])
        below, above = lo - q[:, j], q[:, j] - hi
        out = np.flatnonzero((below > 0) | (above > 0))
        beyond = max(0.0, float(below.max()), float(above.max()))
        report[name] = {
            "lower": lo if math.isfinite(lo) else None,
            "upper": hi if math.isfinite(hi) else None,
            "min_q": float(q[:, j].min()),
            "max_q": float(q[:, j].max()),
            "beyond": beyond,
            "first_t": float(t[out[0]]) if out.size else None,
        }
        if out.size:
            worst = float(q[:, j].min()) if below.max() > above.max() else float(q[:, j].max())
            limit = lo if below.max() > above.max() else hi
            passed.append(
                f"q{j + 1} ({name}) reached {worst:.4g} (limit {limit:.5g}) from t = "
                f"{t[out[0]]:.3g} s"
            )
    if not passed:
        return report, None
    if enforced:
        return report, f"joint limits reached (enforced by the plant): {'; '.join(passed)}"
    return report, (
        f"joint limits passed (the URDF's, not enforced: robot.enforce_joint_limits): "
        f"{'; '.join(passed)}"
    )


def collect_log(built: BuiltDiagram, root_context: Any) -> dict[str, np.ndarray]:
    """The loggers' samples as the log format's arrays: the standard signals
    (:data:`~satfault_drake.diagram.LOG_SIGNALS`, zeros for one the diagram lacks), then the
    blocks' own ``logged`` signals."""
    n = built.robot.n
    names = (*LOG_SIGNALS, *built.extra_signals)
    data: dict[str, Any] = {}
    t: Any = None
    for name, logger in built.loggers.items():
        log = logger.FindLog(root_context)
        if t is None:
            t = log.sample_times().copy()
        data[name] = log.data().T.copy()
    if built.readout is not None:  # the fused controller's signals, from its logged inputs
        inputs = data.pop(FUSED_INPUTS)
        data["state"] = built.readout.input_of("state", inputs)
        signals = built.readout.over(t, inputs)
        data.update({k: v for k, v in signals.items() if k in names and k not in data})
    state = data.pop("state")
    out = {"t": t, "q": state[:, :n], "v": state[:, n:]}
    out.update(data)
    sizes = {"n": n, "p": built.robot.p, "w": built.robot.w, "1": 1}
    for name in LOG_SIGNALS:  # the laws without one log zeros
        out.setdefault(name, np.zeros((len(t), sizes[LOG_SIZES[name]])))
    out["V"] = out["V"][:, 0]
    return {name: out[name] for name in ("t", *names)}


def _integrator_counts(integrator: Any) -> dict[str, float]:
    """The integrator's statistics since it was initialized or its statistics were reset."""
    return {
        "num_derivative_evaluations": integrator.get_num_derivative_evaluations(),
        "num_integrator_steps": integrator.get_num_steps_taken(),
        "num_step_shrinkages_from_error_control": (
            integrator.get_num_step_shrinkages_from_error_control()
        ),
        "num_substep_failures": integrator.get_num_substep_failures(),
        "largest_step_size": integrator.get_largest_step_size_taken(),
        "smallest_adapted_step_size": integrator.get_smallest_adapted_step_size_taken(),
    }


def _merged(a: dict[str, float], b: dict[str, float]) -> dict[str, float]:
    """Two stretches' integrator statistics as one: the counts add, the step sizes' extremes
    are the extremes (NaN where a stretch took no step)."""
    out = {k: a[k] + b[k] for k in a if k.startswith("num_")}
    out["largest_step_size"] = float(np.fmax(a["largest_step_size"], b["largest_step_size"]))
    out["smallest_adapted_step_size"] = float(
        np.fmin(a["smallest_adapted_step_size"], b["smallest_adapted_step_size"])
    )
    return out


def _integrator_stats(simulator: Simulator, earlier: dict[str, float]) -> dict[str, Any]:
    """The run's statistics; ``earlier``: the integrator's before the run guard last reset
    them (the guard's stall windows)."""
    stats: dict[str, Any] = {
        "num_steps_taken": simulator.get_num_steps_taken(),
        "num_discrete_updates": simulator.get_num_discrete_updates(),
        "num_publishes": simulator.get_num_publishes(),
    }
    stats |= _merged(earlier, _integrator_counts(simulator.get_integrator()))
    # JSON has no NaN or inf: statistics that do not apply (no continuous state) are null.
    return {k: (v if math.isfinite(v) else None) for k, v in stats.items()}


# A user's monitor: called after each log period with the built diagram and the simulator's
# context; a text it returns stops the run (status ``stopped``, the text its reason).
Monitor = Callable[[BuiltDiagram, Any], "str | None"]


@drake_errors
def run_simulation(
    scenario: Scenario,
    *,
    progress: bool = False,
    built: BuiltDiagram | None = None,
    warnings: list[str] | None = None,
    monitors: Sequence[Monitor] = (),
) -> RunResult:
    """Builds (unless given) and simulates the scenario in memory; writes nothing.

    The run stops early, with its status and reason in the summary and the log up to then,
    when the state or an estimate becomes non-finite or crosses ``scenario.limits``, the
    Jacobian's condition number crosses its limit (without damping), the wall clock runs out,
    the integrator fails, the user interrupts, or a monitor says so. A run paced by
    ``simulator.target_realtime_rate`` waits after each step in the run guard's sleep, which a
    signal interrupts and the wall-clock cap ends (not Drake's).

    Args:
        scenario: the scenario.
        progress: show a progress bar on stderr.
        built: its built diagram (:func:`~satfault_drake.diagram.build_diagram`, with a law,
            extra blocks...), built from the scenario unless given.
        warnings: the pre-run checks' warnings for the summary
            (:func:`satfault_drake.checks.pre_run_warnings`, computed unless given).
        monitors: the user's stop conditions and probes, each ``monitor(built, context)``
            called after each log period, after the run guard's own checks (which stay);
            a text returned stops the run as ``stopped`` with that reason, None goes on.
            ``built.value(name, context)`` reads any signal on every backend.

    Returns:
        The log, the summary and the built diagram.

    Raises:
        satfault_drake.files.DrakeAssertionError: one of Drake's internal checks failed
            while building (pydrake's SystemExit, raised as this RuntimeError instead).
    """
    if built is None:
        built = build_diagram(scenario)
    if warnings is None:
        warnings = pre_run_warnings(scenario, built.robot, built.law)
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    # Drake paces a run by sleeping inside AdvanceTo, where neither a signal nor the wall
    # cap reaches; the run guard paces it instead, after each step (see _RunGuard.pace).
    simulator.set_target_realtime_rate(0.0)
    if scenario.limits.min_step_size > 0:
        integrator = simulator.get_mutable_integrator()
        integrator.set_requested_minimum_step_size(scenario.limits.min_step_size)
        integrator.set_throw_on_minimum_step_size_violation(True)
    context = simulator.get_mutable_context()
    plant_context = built.plant.GetMyMutableContextFromRoot(context)
    q0: Any = np.asarray(scenario.initial.q, dtype=float)  # Any: pydrake's stubs misname ndarray
    v0: Any = np.asarray(scenario.initial.v, dtype=float)
    built.plant.SetPositions(plant_context, q0)
    built.plant.SetVelocities(plant_context, v0)

    duration = scenario.duration
    bar = _progress_bar(duration) if progress else None
    guard = _RunGuard(built, context)

    # The run advances one log period at a time, the guard's full check between (on the
    # state of a step's end). Within a period it watches the steps' lengths and the wall
    # clock: through the compiled loop's own Python call, once every TICK_EVALUATIONS
    # evaluations (no per-step monitor: it cost 5-7 % of the law-(6) run), or else through a
    # monitor after each step. A sampled loop on a discrete plant needs neither: nothing is
    # integrated, so a period is a bounded number of samples.
    succeeded, check = EventStatus.Succeeded(), guard.check  # (made once, not at every step)

    def monitor(root_context: Any) -> EventStatus:
        stop = check(root_context)
        if stop is not None:
            return EventStatus.ReachedTermination(built.diagram, stop)
        return succeeded

    def paced_monitor(root_context: Any) -> EventStatus:  # (the rate's run: not a fast one)
        stop = check(root_context) if checked else None
        if stop is None:
            stop = guard.pace(root_context.get_time())
        if stop is not None:
            return EventStatus.ReachedTermination(built.diagram, stop)
        return succeeded

    loop = built.loop
    checked = loop is None and context.num_continuous_states() > 0
    if loop is not None:
        loop.set_tick(guard.tick, TICK_EVALUATIONS)
    if guard.paced:
        simulator.set_monitor(paced_monitor)
    elif checked:
        simulator.set_monitor(monitor)
    guard.start(simulator.get_integrator())
    start = time.perf_counter()
    with runtime_warnings() as numeric:  # numpy's overflow etc.: once in the summary, not stderr
        try:
            simulator.Initialize()
            k = 0
            while guard.status == "completed" and context.get_time() < duration:
                k += 1
                simulator.AdvanceTo(min(k * scenario.log_period, duration))
                if guard.status == "completed":  # (not after the monitor's stop)
                    guard.check_all(context)
                for user in monitors if guard.status == "completed" else ():
                    reason = user(built, context)
                    if reason is not None:
                        guard.status, guard.reason = "stopped", str(reason)
                        break
                if bar is not None:
                    bar.update(context.get_time())
        except RunStopError:  # the guard's tick (its status and reason are set)
            pass
        except KeyboardInterrupt:
            guard.status, guard.reason = "interrupted", "interrupted by the user"
        except Exception as e:  # the integrator's, or a block's (e.g. a singular matrix)
            guard.fail(e, context.get_time())
        except SystemExit as e:  # one of Drake's internal checks (files.drake_assertion)
            error = drake_assertion(e)
            if error is None:
                raise
            guard.fail(error, context.get_time())
        finally:  # (the integrator held by the guard held by the monitor held by the
            # simulator: a cycle through C++ that Python's collector cannot see)
            guard.finish()
            if loop is not None:
                loop.set_tick(None)
        status, reason = guard.status, guard.reason
        if bar is not None:
            bar.close()
        log = collect_log(built, context)
        wall_s = time.perf_counter() - start  # the log's collection included (a readout's)
        run_metrics = metrics(log, duration, built.scenario.actuator.u_max)
        limits, limit_warning = joint_limit_report(
            log, *built.robot.joint_limits(), enforced=scenario.robot.enforce_joint_limits
        )
    summary = {
        "scenario": scenario.name,
        "law": built.law.name if built.law is not None else scenario.controller.law,
        "time_model": scenario.time_model.kind,
        "status": status,
        "reason": reason,
        "t_end": float(context.get_time()),
        "duration": duration,
        "wall_s": wall_s,
        "build_s": built.build_s,
        "realtime_factor": float(context.get_time()) / wall_s if wall_s > 0 else math.inf,
        "integrator": scenario.simulator.integration_scheme,
        "accuracy": scenario.simulator.accuracy,
        "stats": _integrator_stats(simulator, guard.earlier_stats),
        "max_jacobian_condition": guard.max_condition,
        "warnings": list(warnings),
        "runtime_warnings": numeric,
        "metrics": run_metrics,
        "robot_notes": built.robot.notes,
        "joint_limits": limits,
        "joint_limit_warning": limit_warning,
    }
    return RunResult(log=log, summary=summary, built=built)


def _json_safe(value: Any) -> Any:
    """JSON has no inf or NaN: they are written as the strings "inf", "-inf" and "nan"."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def _refuse_nonempty(out_dir: Path, force: bool) -> None:
    """A folder that is not empty is refused, unless ``force`` and it is a previous run folder
    (summary.json and nothing but a run's files, no symlink): the API's form of ``--force``."""
    if not is_nonempty_folder(out_dir):
        return
    if not force:
        raise FileExistsError(f"{out_dir}: exists and is not empty (pass force=True to replace it)")
    entries = sorted(p.name for p in out_dir.iterdir()) if out_dir.is_dir() else []
    foreign = [e for e in entries if e not in RUN_FOLDER_FILES or (out_dir / e).is_symlink()]
    if not out_dir.is_dir() or "summary.json" not in entries or foreign:
        what = f"holds {foreign[0]!r}" if foreign else "is not a run folder (no summary.json)"
        raise FileExistsError(
            f"{out_dir}: {what}, so force=True does not replace it (it replaces only a previous "
            "run folder)"
        )


def write_run(result: RunResult, out_dir: Path, *, force: bool = False) -> Path:
    """Writes log.npz, summary.json and scenario.yaml into ``out_dir`` atomically.

    A folder that exists and is not empty is refused (FileExistsError) unless ``force``; a
    symlink is refused (BadInput). ``satfault run`` checks more before it runs
    (:func:`satfault_drake.files.check_output_folder`: ``--force`` replaces only a run folder).
    """
    given = Path(out_dir)
    out_dir = resolve_output(given, "")  # the folder checked is the folder written
    _refuse_nonempty(out_dir, force)
    with atomic_folder(out_dir, replace=force) as tmp:
        np.savez(tmp / "log.npz", **result.log)  # type: ignore[arg-type]  # numpy's stub
        summary = json.dumps(_json_safe(result.summary), indent=2, allow_nan=False)
        (tmp / "summary.json").write_text(summary + "\n")
        (tmp / "scenario.yaml").write_text(dump_scenario(result.built.scenario))
    result.out_dir = given
    return given


@drake_errors
def simulate(
    scenario: Scenario,
    out_dir: str | Path | None = None,
    *,
    force: bool = False,
    progress: bool = False,
) -> RunResult:
    """Runs the scenario; with ``out_dir``, writes its log and summary there.

    An ``out_dir`` that exists and is not empty is refused (FileExistsError) before the run,
    unless ``force``.

    Args:
        scenario: The scenario (:func:`~satfault_drake.scenario.load_scenario`).
        out_dir: The run folder to write (str or pathlib.Path), or None to write nothing.
        force: Whether to replace a previous run folder at ``out_dir``.
        progress: Whether to draw a progress bar on stderr.

    Returns:
        The run: its log, summary and diagram.

    Raises:
        ScenarioError: An argument or a field that is not allowed; one line.
        FileExistsError: ``out_dir`` holds something and ``force`` is False.
    """
    _check_simulate_arguments(scenario, out_dir, force, progress)
    if out_dir is not None:
        _refuse_nonempty(resolve_output(out_dir, ""), force)
    result = run_simulation(scenario, progress=progress)
    if out_dir is not None:
        write_run(result, Path(out_dir), force=force)
    return result


def _check_simulate_arguments(scenario: Any, out_dir: Any, force: Any, progress: Any) -> None:
    check_scenario_argument(scenario, "simulate")
    check_argument(
        "simulate",
        "out_dir",
        out_dir,
        out_dir is None or (isinstance(out_dir, str | PathLike) and "\0" not in str(out_dir)),
        "None, or a folder's path (str or pathlib.Path)",
        ScenarioError,
    )
    for name, value in (("force", force), ("progress", progress)):
        ok = isinstance(value, bool | np.bool_)
        check_argument("simulate", name, value, ok, "True or False", ScenarioError)


def load_log(run_dir: str | Path) -> dict[str, np.ndarray]:
    """Reads a run's log.npz (a run folder, or the file) back as a dict of arrays.

    Args:
        run_dir: A run folder, or a log's .npz file (str or pathlib.Path).

    Returns:
        The logged signals by name (``t`` the sample times).

    Raises:
        RunFolderError: ``run_dir`` is not a path, or no readable log; one line.
    """
    ok = isinstance(run_dir, str | PathLike) and "\0" not in str(run_dir)
    check_argument(
        "load_log", "run_dir", run_dir, ok, "a run folder or .npz file (str or pathlib.Path)",
        RunFolderError,
    )  # fmt: skip
    return read_log(run_dir)


@dc.dataclass
class StoredRun:
    """A run folder read back: its log, its resolved scenario and its summary (None if absent)."""

    path: Path
    log: dict[str, np.ndarray]
    scenario: Scenario
    summary: dict[str, Any] | None


def load_run(run_dir: str | Path, signals: tuple[str, ...] = ()) -> StoredRun:
    """Reads a run folder (log.npz, scenario.yaml, summary.json when present).

    Raises :class:`satfault_drake.files.RunFolderError` (one line) when it is not a complete
    run folder or its log lacks one of ``signals``.
    """
    folder = run_folder(run_dir)
    log = read_log(folder, signals)
    return StoredRun(folder, log, load_scenario(folder / "scenario.yaml"), read_summary(folder))


STOP_STATUSES = (
    "diverged", "singular", "wall_clock_limit", "stalled", "integrator_failure", "failed",
    "interrupted", "stopped",
)  # fmt: skip


def wall_time_cap(scenario: Scenario) -> float:
    """The run's wall-clock budget [s]: limits.max_wall_time, or 60 s + per second × duration."""
    return scenario.limits.wall_time_cap(scenario.duration)


# Within a log period, the run guard's monitor checks every this many steps ...
FULL_CHECK_STEPS = 100
# ... or its tick (the compiled loop's call) the steps' lengths and the clock every this many
# evaluations (an RK3 step takes three or more).
TICK_EVALUATIONS = 256


# A paced run may run this far ahead of the wall clock [s] before it sleeps (a sleep per
# step of a fine-stepped run would cost more than the pacing it buys).
PACE_AHEAD_S = 1e-3


class RunStopError(Exception):
    """Raised by the run guard's tick, inside an evaluation, to end the run (its status and
    reason are the guard's)."""


class _RunGuard:
    """Watches a run; says why it must stop (or None).

    The full check (:meth:`check_all`) runs after each log period of simulated time (the run
    advances one period at a time): non-finite values of the plant's and the diagram's state,
    the bound of ``scenario.limits`` on |q̇|, the estimates Θ̂, ξ and δ̂ read from their blocks'
    output ports (so the check is the same for every backend and both time models), the
    Jacobian's condition number (the reference block's cached J, or the fused controller's
    readout), and the wall clock. Within a period, the stall (the steps' lengths) and the wall
    clock are watched by :meth:`check`, a monitor after each step that acts every
    :data:`FULL_CHECK_STEPS` steps and then runs the full check too, or, where the compiled
    loop calls Python at every evaluation anyway, by :meth:`tick` from that call every
    :data:`TICK_EVALUATIONS` evaluations (it reads no state: an evaluation's is a stage's, not
    a step's end). A per-step check of all of it cost 13-19 % of a run's wall time, a monitor
    that does nothing 5 % of the law-(6) run (README, Performance).

    A run is stalled when ``limits.stall_steps`` steps in a row were all shorter than the
    floor (``limits.stall_step_size``, at most 1 % of the largest step and of the sample
    period): the steps are counted in windows of at least that many (the integrator's
    statistics, reset at each window's end and summed into the run's), each window's largest
    step compared with the floor, so a stall is seen within twice ``stall_steps`` steps.
    """

    def __init__(self, built: BuiltDiagram, root_context: Any) -> None:
        self.status, self.reason = "completed", ""
        self.max_condition = 0.0
        lim = built.scenario.limits
        self._lim = lim
        self._damped = built.scenario.controller.damping > 0
        self._plant = built.plant
        self._plant_context = built.plant.GetMyContextFromRoot(root_context)
        self._n = built.robot.n
        self._p = built.robot.p
        # |x| <= bound over the diagram's continuous state, in the diagram's order of systems:
        # the plant's velocities are bounded, everything else only has to be finite.
        bounds = []
        for system in built.diagram.GetSystems():
            size = system.GetMyContextFromRoot(root_context).num_continuous_states()
            bound = np.full(size, np.inf)
            if system is built.plant:
                bound[self._n :] = lim.max_velocity
            bounds.append(bound)
        self._bound = np.concatenate(bounds) if bounds else np.zeros(0)
        # The states their blocks declare guarded (State.guard), in the blocks' order, read
        # from the port of the system carrying them (a block's, or the fused controller's).
        self._estimates: list[tuple[str, Any, Any, Any, float]] = []
        for declared in built.blocks:
            state = declared.state
            if not isinstance(state, State) or state.guard is None:
                continue
            block: Any = built.owners[declared.name]
            port = block.GetOutputPort(state.port)
            context = port.get_system().GetMyContextFromRoot(root_context)
            limit = lim.max_estimate if state.guard == "estimate" else np.inf
            self._estimates.append((state.port, block, port, context, limit))
        self._estimate_bound = np.concatenate(  # every estimate's entries, checked at once
            [np.full(port.size(), limit) for _, _, port, _, limit in self._estimates]
            or [np.zeros(0)]
        )
        # J at the time given, from the run's context (None: no block outputs J)
        self._J: Callable[[float], Any] | None = None
        if built.jacobian is not None:  # the fused controller: J from its readout
            fused: Any = built.systems[FUSED_NAME]
            inputs = fused.GetOutputPort(FUSED_INPUTS)
            fused_context = inputs.get_system().GetMyContextFromRoot(root_context)
            jacobian = built.jacobian
            self._J = lambda t: jacobian.at(t, inputs.Eval(fused_context))["J"]
        elif any("J" in b.outputs for b in built.blocks):
            J_port: Any = built.port("J")
            ref_context = J_port.get_system().GetMyContextFromRoot(root_context)
            self._J = lambda t: J_port.Eval(ref_context)
        self._steps = 0  # the monitor's, since its last check
        self._deadline = math.inf
        # simulator.target_realtime_rate: simulated seconds per wall second (0: unpaced)
        self._rate = built.scenario.simulator.target_realtime_rate
        self.paced = self._rate > 0
        self._paced_from = 0.0
        self._cap = wall_time_cap(built.scenario)
        sampled = built.scenario.time_model.kind != "continuous"
        self._stall_floor = min(
            lim.stall_step_size,
            0.01 * built.scenario.simulator.max_step_size,
            0.01 * built.scenario.time_model.period if sampled else math.inf,
        )
        self._integrator: Any = None
        # the integrator's statistics before its last reset (the stall's windows)
        self.earlier_stats: dict[str, float] = {}

    def start(self, integrator: Any) -> None:
        """Starts the wall clock and the stall's first window (the integrator's steps)."""
        self._paced_from = time.perf_counter()
        self._deadline = self._paced_from + self._cap
        self._integrator = integrator
        self.earlier_stats = {  # none yet: no count, no step
            k: math.nan if k.endswith("_size") else 0 for k in _integrator_counts(integrator)
        }

    def finish(self) -> None:
        """Lets go of the integrator (the statistics stay in ``earlier_stats``)."""
        self._integrator = None

    def _stalled(self) -> str | None:
        """Stops a run whose window of at least limits.stall_steps steps took none as long as
        the floor; otherwise starts the next window once this one is full. A window is the
        integrator's statistics since their last reset, so its largest step is Drake's."""
        integrator = self._integrator
        n = integrator.get_num_steps_taken()
        if n < self._lim.stall_steps:
            return None
        if integrator.get_largest_step_size_taken() < self._stall_floor:
            return self._stop(
                "stalled",
                f"{n} integrator steps in a row shorter than {self._stall_floor:.3g} s "
                "(limits.stall_step_size): a stiff or stuck run; hint: lower the gains, or "
                "raise limits.stall_steps or set limits.stall_step_size = 0 to let it go on",
            )
        self.earlier_stats = _merged(self.earlier_stats, _integrator_counts(integrator))
        integrator.ResetStatistics()
        return None

    def _stop(self, status: str, reason: str) -> str:
        self.status, self.reason = status, reason
        return reason

    def fail(self, error: Exception, t: float) -> None:
        """Records an exception raised while simulating as the run's stop."""
        text = str(error).strip()
        first = text.splitlines()[0] if text else "no message"
        if isinstance(error, RuntimeError) and any(
            word in text.lower() for word in ("step size", "integrat", "error control", "converge")
        ):
            self._stop("integrator_failure", f"the integrator could not proceed: {first}")
        else:
            self._stop("failed", f"{type(error).__name__} at t = {t:.6g} s: {first}")

    def check(self, root_context: Any) -> str | None:
        """The monitor's, after each step: every FULL_CHECK_STEPS steps, the stall's window
        and the full check."""
        self._steps += 1
        if self._steps < FULL_CHECK_STEPS:
            return None
        self._steps = 0
        stop = self._stalled()
        return stop if stop is not None else self.check_all(root_context)

    def tick(self) -> None:
        """The compiled loop's, every TICK_EVALUATIONS evaluations: the stall's window and the
        wall clock; raises :class:`RunStopError` to end the run."""
        stop = self._stalled() or self._clock()
        if stop is not None:
            raise RunStopError(stop)

    def pace(self, t: float) -> str | None:
        """Waits until the wall clock reaches simulated time ``t`` at the target real-time
        rate, as Drake's Simulator does after each step, but in Python's sleep, which a
        signal interrupts (SIGINT, and SIGTERM or SIGHUP under the CLI, raise
        KeyboardInterrupt in it), and never past the wall-clock cap, where the run stops."""
        due = self._paced_from + t / self._rate
        while (now := time.perf_counter()) < due - PACE_AHEAD_S:
            if now > self._deadline:
                return self._clock()
            time.sleep(min(due, self._deadline + PACE_AHEAD_S) - now)
        return None

    def check_all(self, root_context: Any) -> str | None:
        """Every check but the stall's (see the class docstring)."""
        t = root_context.get_time()
        state = root_context.get_continuous_state_vector().CopyToVector()
        if not (np.abs(state) <= self._bound).all():
            return self._diagnose(state)
        x = self._plant.GetPositionsAndVelocities(self._plant_context)  # a discrete plant's too
        if not (np.isfinite(x).all() and (np.abs(x[self._n :]) <= self._lim.max_velocity).all()):
            return self._diagnose(state)
        estimates = [port.Eval(context) for _, _, port, context, _ in self._estimates]
        if estimates and not (np.abs(np.concatenate(estimates)) <= self._estimate_bound).all():
            for (label, system, _, _, limit), values in zip(
                self._estimates, estimates, strict=True
            ):
                if (np.abs(values) <= limit).all():
                    continue
                if not np.all(np.isfinite(values)):
                    return self._stop("diverged", f"non-finite {label} ({system.get_name()})")
                return self._stop(
                    "diverged",
                    f"|{label}| entry {np.abs(values).max():.3g} above limits.max_estimate = "
                    f"{limit:g}",
                )
        stop = self._check_condition(t)
        return stop if stop is not None else self._clock()

    def _clock(self) -> str | None:
        """Stops a run over its wall-clock budget."""
        if time.perf_counter() > self._deadline:
            if math.isfinite(self._lim.max_wall_time):
                why = f"limits.max_wall_time = {self._lim.max_wall_time:g} s reached"
            else:
                why = (
                    f"the default wall-time cap {self._cap:g} s reached (60 s + "
                    f"limits.wall_time_per_second = {self._lim.wall_time_per_second:g} per "
                    "simulated second); hint: set limits.max_wall_time for a longer run"
                )
            return self._stop("wall_clock_limit", why)
        return None

    def _diagnose(self, state: np.ndarray) -> str:
        """Why the continuous state failed the fast check."""
        x = self._plant.GetPositionsAndVelocities(self._plant_context)
        if not np.all(np.isfinite(x)):
            return self._stop("diverged", "non-finite plant state (q, q̇)")
        v = np.abs(x[self._n :])
        if v.max() > self._lim.max_velocity:
            j = int(np.argmax(v))
            return self._stop(
                "diverged",
                f"|q̇_{j + 1}| = {v[j]:.3g} rad/s above limits.max_velocity = "
                f"{self._lim.max_velocity:g}",
            )
        return self._stop("diverged", "non-finite continuous state")

    def _check_condition(self, t: float) -> str | None:
        """Stops the run near a singular configuration (unless the reference is damped)."""
        if self._J is None:
            return None
        J = np.asarray(self._J(t)).reshape(self._p, self._n)
        cond = condition_number(J) if np.isfinite(J).all() else math.inf
        self.max_condition = max(self.max_condition, cond)
        if cond <= self._lim.max_jacobian_condition or self._damped:
            return None
        q = self._plant.GetPositions(self._plant_context)
        return self._stop(
            "singular",
            f"near a singular configuration q = [{', '.join(f'{a:.4g}' for a in q)}] (cond J = "
            f"{cond:.3g} above limits.max_jacobian_condition = "
            f"{self._lim.max_jacobian_condition:g}; controller.damping > 0 passes through it)",
        )


def _progress_bar(duration: float) -> ProgressBar:
    """Simulated time against the duration, shown after 2 s of wall time."""

    def describe(t: float, elapsed: float) -> str:
        return f"t = {t:7.2f} / {duration:g} s  ({elapsed:5.1f} s wall)"

    return ProgressBar(duration, describe, delay=2.0, interval=0.2)
