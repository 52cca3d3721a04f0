"""The paper's figures from run logs, and the rendered block diagram of a scenario.

    log = load_log("runs/fig3")
    save_figure(fig_tracking(log, "Fig. 3"), "fig3.png")

Figures are drawn on matplotlib's Agg canvas through :class:`matplotlib.figure.Figure` (no
pyplot, no display, no global figure registry), so they work headless and in tests. The task
coordinates are the paper's (x, y) = the log's ``x[:, 0]``, ``x[:, 1]``; units are SI (m, s, N·m).

- :func:`fig_tracking`: end-effector path against the desired one, and x(t), y(t) (Figs. 1, 3).
- :func:`fig_torques`: commanded τᵖ and applied torque of each joint with ±ū (Figs. 2, 4).
- :func:`fig_error_norms`: ‖e(t)‖ of several runs on one log-scale axis (Fig. 5).
- :func:`fig_quick_look`: every signal of one run on one page.
- :func:`fig_touch_experiment`: the path in the plane Oyz and the commanded torques of a Touch
  run, in mm and mN·m (Figs. 6 and 7); :func:`fig_null_space`: a redundant arm's self-motion.
- :func:`fig_effect_sweeps`: the tracking error over each device effect's magnitude, from the
  sweeps' results tables (one panel per effect, one line per law).
- :func:`block_diagram_dot`, :func:`render_svg`: the Drake diagram of a scenario as a
  deterministic SVG (graphviz ``dot``).
"""

from __future__ import annotations

import hashlib
import math
import re
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from satfault_drake.files import BadInput, write_atomic

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from satfault_drake.scenario import Scenario

Log = Mapping[str, np.ndarray]


def law_label(name: str) -> str:
    """A law's name in figures (:attr:`satfault_drake.laws.Law.label`: "law (2)"), or its
    ``controller.law`` name when it has none or cannot be resolved here."""
    from satfault_drake.laws import resolve_law
    from satfault_drake.scenario import ScenarioError

    try:
        return resolve_law(name).label or name
    except ScenarioError:
        return name


ACTUAL_STYLE = dict(color="C0", lw=1.5)
# Drawn on top of the actual path, so it stays visible where tracking is exact.
DESIRED_STYLE = dict(color="k", lw=1.1, ls="--", zorder=3)
LIMIT_STYLE = dict(color="C3", lw=1.0, ls=":")
# A commanded torque more than this many times the readable range (limits, applied torque) is
# drawn clipped, with its peak written on the axis.
OFF_SCALE_FACTOR = 3.0


# --------------------------------------------------------------------------------------------
# Helpers.


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _fmt_vec(values: Sequence[float]) -> str:
    return "[" + ", ".join("∞" if math.isinf(v) else f"{v:g}" for v in values) + "]"


def scenario_caption(scenario: Scenario) -> str:
    """A short caption of a scenario: its law, ū (N·m) and δ, e.g. for figure titles."""
    a = scenario.actuator
    parts = [law_label(scenario.controller.law)]
    if all(math.isinf(u) for u in a.u_max):
        parts.append("no saturation")
    else:
        parts.append(f"ū = {_fmt_vec(a.u_max)} N·m")
    if any(d > 0 for d in a.delta):
        onset = f" from t = {a.fault_onset:g} s" if a.fault_onset > 0 else ""
        parts.append(f"δ = {_fmt_vec(a.delta)}{onset}")
    else:
        parts.append("no fault")
    if scenario.time_model.kind == "sampled":
        parts.append(f"sampled at {1.0 / scenario.time_model.period:g} Hz")
    return ", ".join(parts)


def save_figure(fig: Figure, path: str | Path, *, dpi: int = 120) -> Path:
    """Writes the figure as PNG to ``path`` atomically (a temporary file renamed into place)."""
    return write_atomic(path, lambda f: fig.savefig(f, format="png", dpi=dpi))


def _robust_max_abs(values: np.ndarray) -> float:
    finite = np.abs(values[np.isfinite(values)])
    return float(np.percentile(finite, 99.5)) if finite.size else 0.0


def _finite_max_abs(values: np.ndarray) -> float:
    finite = np.abs(values[np.isfinite(values)])
    return float(finite.max()) if finite.size else 0.0


def _torque_range(
    commanded: np.ndarray, applied: np.ndarray, u_max: Sequence[float]
) -> tuple[float | None, float]:
    """The symmetric y limit for a torque axis (None: autoscale) and the commanded peak.

    The readable range is set by the finite limits and the applied torque; a commanded torque
    far beyond it (law (6) under saturation asks for 10⁴ N·m) would flatten everything else, so
    the axis is then clipped and the caller notes the peak.
    """
    finite_u = [u for u in u_max if math.isfinite(u)]
    # With limits, the applied torque stays within them and the command may run far beyond;
    # without, the command is the applied torque over (1 - δ): both set the range. Percentiles
    # leave out the start-up spike of a few samples.
    typical = [applied] if finite_u else [applied, commanded]
    core = max(
        [*finite_u, *(_robust_max_abs(v) for v in typical)],
    )
    peak = max(_finite_max_abs(commanded), _finite_max_abs(applied))
    if core > 0 and peak > OFF_SCALE_FACTOR * core:
        return 1.2 * core, peak
    return None, peak


def _limit_lines(ax: Axes, u_max: Sequence[float], colors: Sequence[str] | None = None) -> None:
    seen = set()
    for j, u in enumerate(u_max):
        if not math.isfinite(u):
            continue
        style = dict(LIMIT_STYLE)
        if colors is not None:
            style["color"] = colors[j]
        key = (u, style["color"])
        if key in seen:
            continue
        seen.add(key)
        label = f"±ū = ±{u:g} N·m" if colors is None else f"±ū{j + 1} = ±{u:g} N·m"
        ax.axhline(u, label=label, **style)
        ax.axhline(-u, **style)


def _note(ax: Axes, text: str, loc: str = "upper right") -> None:
    x, ha = (0.98, "right") if "right" in loc else (0.02, "left")
    y, va = (0.96, "top") if "upper" in loc else (0.04, "bottom")
    ax.text(
        x,
        y,
        text,
        transform=ax.transAxes,
        ha=ha,
        va=va,
        fontsize=8,
        bbox=dict(boxstyle="round,pad=0.3", fc="white", ec="0.7", alpha=0.9),
    )


def _error_norm(log: Log) -> np.ndarray:
    return np.linalg.norm(np.asarray(log["e"]), axis=1)


# --------------------------------------------------------------------------------------------
# The paper's figures.


def _plot_path(ax: Axes, log: Log) -> None:
    x, xd = np.asarray(log["x"]), np.asarray(log["x_d"])
    ax.plot(xd[:, 0], xd[:, 1], label="desired $X^d$", **DESIRED_STYLE)
    ax.plot(x[:, 0], x[:, 1], label="end effector $X$", **ACTUAL_STYLE)
    ax.plot(x[0, 0], x[0, 1], "o", color="C0", ms=5, label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("end-effector path")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def _plot_coordinate(ax: Axes, log: Log, k: int, name: str, *, legend: bool = True) -> None:
    t = np.asarray(log["t"])
    ax.plot(t, np.asarray(log["x_d"])[:, k], label=f"desired ${name}^d$", **DESIRED_STYLE)
    ax.plot(t, np.asarray(log["x"])[:, k], label=f"${name}$", **ACTUAL_STYLE)
    ax.set_ylabel(f"{name} [m]")
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(fontsize=8, loc="upper right")


def fig_tracking(log: Log, title: str) -> Figure:
    """The end-effector path (x, y) against the desired one, and x(t), y(t) (Figs. 1 and 3)."""
    fig = _new_figure(12.0, 5.2)
    axes = fig.subplot_mosaic([["path", "x"], ["path", "y"]], width_ratios=[1.0, 1.35])
    _plot_path(axes["path"], log)
    _plot_coordinate(axes["x"], log, 0, "x")
    _plot_coordinate(axes["y"], log, 1, "y")
    axes["x"].set_title("task coordinates against time")
    axes["x"].sharex(axes["y"])
    axes["x"].tick_params(labelbottom=False)
    axes["y"].set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def _set_torque_ylim(
    ax: Axes,
    commanded: np.ndarray,
    applied: np.ndarray,
    u_max: Sequence[float],
    what: str | None,
) -> None:
    """Clips an axis whose command is off scale (noting its peak unless ``what`` is None)."""
    lim, peak = _torque_range(commanded, applied, u_max)
    if lim is not None:
        ax.set_ylim(-lim, lim)
        if what is not None:
            _note(ax, f"{what} off scale: peak |{what}| = {peak:.3g} N·m", "lower right")
        return
    finite_u = [u for u in u_max if math.isfinite(u)]
    if finite_u:  # keep the ±ū lines clear of the frame
        lo, hi = ax.get_ylim()
        margin = 1.15 * max(finite_u)
        ax.set_ylim(min(lo, -margin), max(hi, margin))


def _plot_torque_axis(
    ax: Axes,
    t: np.ndarray,
    commanded: np.ndarray,
    applied: np.ndarray,
    u: float,
    joint: int,
    *,
    legend: bool = True,
) -> None:
    # Applied torque broad and pale, the command thin on top: both stay visible where equal.
    ax.plot(t, applied, color="C0", lw=2.4, alpha=0.55, label=f"applied $\\tau_{joint}$")
    ax.plot(t, commanded, color="C1", lw=0.9, label=f"commanded $\\tau^p_{joint}$")
    _limit_lines(ax, [u])
    _set_torque_ylim(ax, commanded, applied, [u], "$\\tau^p$" if legend else None)
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(fontsize=8, loc="upper right", ncols=3)


def fig_torques(
    log: Log, u_max: Sequence[float], title: str, *, zoom: float | None = 3.0
) -> Figure:
    """Commanded τᵖ and applied torque of each joint against time, with ±ū where finite.

    The paper's Figs. 2 and 4. A commanded torque far beyond the limits is clipped on the axis,
    and its peak is written there. With ``zoom`` [s] (and a run at least twice as long), a
    second column shows the first ``zoom`` seconds, where saturation and chatter happen.
    """
    t = np.asarray(log["t"])
    cmd, applied = np.asarray(log["tau_cmd"]), np.asarray(log["tau_applied"])
    n = cmd.shape[1]
    if len(u_max) != n:
        raise ValueError(f"u_max has {len(u_max)} entries for {n} joints")
    zoomed = zoom is not None and t.size > 1 and t[-1] >= 2 * zoom
    fig = _new_figure(13.0 if zoomed else 11.0, 2.0 + 2.3 * n)
    axes = fig.subplots(
        n, 2 if zoomed else 1, squeeze=False, width_ratios=[2.2, 1.0] if zoomed else None
    )
    for j in range(n):
        u = float(u_max[j])
        ax = axes[j, 0]
        _plot_torque_axis(ax, t, cmd[:, j], applied[:, j], u, j + 1)
        ax.set_ylabel(f"joint {j + 1} torque [N·m]")
        if zoomed:
            first = t <= zoom + 1e-9
            zax = axes[j, 1]
            _plot_torque_axis(
                zax, t[first], cmd[first, j], applied[first, j], u, j + 1, legend=False
            )
            zax.set_xlim(0.0, zoom)
            zax.set_ylim(ax.get_ylim())
    for ax in axes[:-1].flat:
        ax.tick_params(labelbottom=False)
    for ax in axes[1:, 0]:
        ax.sharex(axes[0, 0])
    axes[-1, 0].set_xlabel("t [s]")
    if zoomed:
        axes[0, 1].set_title(f"the first {zoom:g} s")
        axes[-1, 1].set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def fig_error_norms(logs: Mapping[str, Log], title: str = "Norms of the tracking errors") -> Figure:
    """‖e(t)‖ of each labelled log on one log-scale axis (the paper's Fig. 5)."""
    fig = _new_figure(10.0, 4.8)
    ax = fig.subplots()
    styles = ["-", "--", "-.", ":"]
    for k, (label, log) in enumerate(logs.items()):
        e = _error_norm(log)
        ax.semilogy(log["t"], np.where(e > 0, e, np.nan), ls=styles[k % 4], lw=1.4, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖e(t)‖ [m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=9, loc="best")
    ax.set_title(title)
    return fig


# --------------------------------------------------------------------------------------------
# The experiment (section 5) in simulation, and the redundant arm.


def fig_touch_experiment(log: Log, u_max: Sequence[float], title: str) -> Figure:
    """The paper's Figs. 6 and 7 from a Touch run: (a) the path in the vertical plane Oyz
    against the desired one, (b) the commanded torques τᵖ with ±ū, in the paper's mm and mN·m.

    The log's task coordinates are the paper's (x, y, z) (task_axes [0, 2, 1] of the Touch
    scenarios), y up; the plane's horizontal axis is z.
    """
    t = np.asarray(log["t"])
    x, xd = 1e3 * np.asarray(log["x"]), 1e3 * np.asarray(log["x_d"])
    cmd = 1e3 * np.asarray(log["tau_cmd"])
    fig = _new_figure(13.0, 5.0)
    ax_path, ax_tau = fig.subplots(1, 2, width_ratios=[1.0, 1.5])
    ax_path.plot(xd[:, 2], xd[:, 1], label="desired $X_0$", **DESIRED_STYLE)
    ax_path.plot(x[:, 2], x[:, 1], label="end effector", **ACTUAL_STYLE)
    ax_path.plot(x[0, 2], x[0, 1], "o", color="C0", ms=5, label="start")
    ax_path.set_xlabel("z [mm]")
    ax_path.set_ylabel("y [mm]")
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.grid(True, alpha=0.3)
    ax_path.legend(fontsize=8, loc="best")
    ax_path.set_title("(a) tracking on the vertical plane Oyz")
    for j in range(cmd.shape[1]):
        ax_tau.plot(t, cmd[:, j], lw=0.8, color=f"C{j}", label=f"$\\tau^p_{j + 1}$")
        u = 1e3 * float(u_max[j])
        if math.isfinite(u):
            ax_tau.axhline(u, color=f"C{j}", lw=0.8, ls=":")
            ax_tau.axhline(-u, color=f"C{j}", lw=0.8, ls=":")
    finite = [1e3 * u for u in u_max if math.isfinite(u)]
    peak = _finite_max_abs(cmd)
    if finite and peak > OFF_SCALE_FACTOR * max(finite):
        ax_tau.set_ylim(-1.5 * max(finite), 1.5 * max(finite))
        _note(ax_tau, f"off scale: peak |τᵖ| = {peak:.3g} mN·m", "lower right")
    ax_tau.set_xlabel("t [s]")
    ax_tau.set_ylabel("commanded torque [mN·m]")
    ax_tau.grid(True, alpha=0.3)
    ax_tau.legend(fontsize=8, loc="upper right", ncols=3)
    ax_tau.set_title("(b) command torques (dotted: ±ū)")
    fig.suptitle(title)
    return fig


def fig_effect_sweeps(
    tables: Mapping[str, Sequence[Mapping[str, str]]],
    labels: Mapping[str, str],
    metric: str = "mean_e_tail",
    title: str = "Which device effect does what",
) -> Figure:
    """One panel per effect: ``metric`` [m, shown in mm] against the effect's magnitude, one
    line per law. ``tables`` maps an effect to its sweep's results.csv rows (dicts of text,
    as :mod:`csv` reads them), ``labels`` the effect to its axis label. The magnitude is the
    last axis column; with two axes, each value of the first is its own line (solid for the
    first value, dashed for the next). A run that did not complete is marked with its
    status's initial.
    """
    fig = _new_figure(4.2 * len(tables), 3.8)
    axes = np.atleast_1d(fig.subplots(1, len(tables), sharey=True))
    fixed = {"point", "scenario", "law", "status", "reason", "t_end", "wall_s"}
    for ax, (effect, rows) in zip(axes, tables.items(), strict=True):
        columns = [k for k in rows[0] if k not in fixed and "." in k]
        axis, first = columns[-1], columns[0] if len(columns) > 1 else None
        groups = sorted({(r["law"], r[first] if first else "") for r in rows})
        firsts = sorted({g[1] for g in groups})
        laws = sorted({g[0] for g in groups})
        for law, value in groups:
            mine = [r for r in rows if r["law"] == law and (r[first] if first else "") == value]
            mine.sort(key=lambda r: float(r[axis]))
            xs = [float(r[axis]) for r in mine]
            ys = [float(r[metric]) * 1e3 if r.get(metric) else math.nan for r in mine]
            color = f"C{laws.index(law)}"
            label = law_label(law) + (f", {first.split('.')[-1]} = {value}" if first else "")
            ls = ("-", "--", ":")[firsts.index(value) % 3]
            ax.plot(xs, ys, "o", ls=ls, color=color, label=label)
            for x, r in zip(xs, mine, strict=True):
                if r["status"] != "completed":
                    ax.annotate(
                        r["status"][0],
                        (x, 0.03),
                        xycoords=("data", "axes fraction"),
                        color=color,
                        ha="center",
                    )
        ax.set_yscale("log")
        magnitudes = [float(r[axis]) for r in rows]
        if min(magnitudes) > 0 and max(magnitudes) > 20 * min(magnitudes):
            ax.set_xscale("log")  # magnitudes over decades (encoder counts)
        ax.set_xlabel(labels.get(effect, axis))
        ax.grid(True, alpha=0.3, which="both")
        ax.set_title(effect)
        ax.legend(fontsize=7)
    axes[0].set_ylabel(f"{metric} [mm]")
    fig.suptitle(title)
    return fig


def null_space_motion(log: Log, robot: object) -> dict[str, np.ndarray]:
    """The motion a redundant arm makes that the task does not see, along a run's log.

    ``speed`` = ‖(I − J⁺J) q̇‖, the joint velocity in the null space of J, and ``phi`` = q1 + q2 +
    q3 (the sum of the joint angles: the last link's orientation for a planar arm), which the
    task leaves free. ``robot`` is the run's :class:`satfault_drake.robot.RobotModel`.
    """
    q, v = np.asarray(log["q"]), np.asarray(log["v"])
    n = q.shape[1]
    speed = np.empty(len(q))
    for k in range(len(q)):
        J = robot.jacobian(q[k])
        J_pinv = J.T @ np.linalg.inv(J @ J.T)
        speed[k] = np.linalg.norm((np.eye(n) - J_pinv @ J) @ v[k])
    return {"t": np.asarray(log["t"]), "speed": speed, "phi": q.sum(axis=1)}


def fig_null_space(log: Log, robot: object, title: str) -> Figure:
    """A redundant arm's joint angles, its null-space speed and the free orientation φ."""
    motion = null_space_motion(log, robot)
    t = motion["t"]
    fig = _new_figure(11.0, 7.0)
    ax_q, ax_phi, ax_speed = fig.subplots(3, 1, sharex=True)
    for j in range(np.asarray(log["q"]).shape[1]):
        ax_q.plot(t, np.asarray(log["q"])[:, j], lw=1.2, label=f"$q_{j + 1}$")
    ax_q.set_ylabel("joint angle [rad]")
    ax_q.legend(fontsize=8, loc="upper right", ncols=3)
    ax_phi.plot(t, motion["phi"], color="C3", lw=1.2)
    ax_phi.set_ylabel("φ = Σ q [rad]")
    ax_speed.semilogy(t, np.where(motion["speed"] > 0, motion["speed"], np.nan), lw=1.0)
    ax_speed.set_ylabel("‖(I − J⁺J) q̇‖ [rad/s]")
    ax_speed.set_xlabel("t [s]")
    for ax in (ax_q, ax_phi, ax_speed):
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(title)
    return fig


# --------------------------------------------------------------------------------------------
# One run on one page.


def _joint_colors(n: int) -> list[str]:
    return [f"C{j % 10}" for j in range(n)]


# Up to this many joints a torque panel is drawn in N·m; beyond, each joint's torque as a
# fraction of its limit (τ_j/ū_j, ±1 at the limits), whatever the joints' sizes.
TORQUE_SI_MAX_JOINTS = 3
# Up to this many parameters Θ̂ is drawn entry by entry with a legend; beyond, as Θ̂_k/Θ_k on
# heat strip.
THETA_LEGEND_MAX = 8
# There, a heat strip of each estimate's relative error (Θ̂_k − Θ_k)/|Θ_k|, a Θ_k below this
# fraction of the largest |Θ_k| taken as that fraction (a ratio to zero says nothing).
THETA_FLOOR = 1e-3


def _legend_columns(count: int) -> int:
    return min(count, 4)


def _plot_torques_all(
    ax: Axes,
    t: np.ndarray,
    tau: np.ndarray,
    ref: np.ndarray,
    u_max: Sequence[float],
    what: str,
    *,
    legend: bool = True,
) -> None:
    n = tau.shape[1]
    colors = _joint_colors(n)
    finite = all(math.isfinite(u) and u > 0 for u in u_max)
    if n > TORQUE_SI_MAX_JOINTS and finite:
        scale = np.asarray(u_max, dtype=float)
        for j in range(n):
            ax.plot(t, tau[:, j] / scale[j], color=colors[j], lw=1.0, label=f"joint {j + 1}")
        ax.axhline(1.0, label="±ū (the limits)", **LIMIT_STYLE)
        ax.axhline(-1.0, **LIMIT_STYLE)
        _set_torque_ylim(ax, tau / scale, ref / scale, [1.0] * n, None)
        ax.set_ylabel(r"$\tau_j/\bar u_j$ (fraction of the limit)")
    else:
        for j in range(n):
            ax.plot(t, tau[:, j], color=colors[j], lw=1.0, label=f"joint {j + 1}")
        _limit_lines(ax, u_max, colors if len(set(u_max)) > 1 else None)
        _set_torque_ylim(ax, tau, ref, u_max, what)
        ax.set_ylabel("torque [N·m]")
    ax.grid(True, alpha=0.3)
    if legend:
        handles, labels = ax.get_legend_handles_labels()
        ax.legend(
            handles, labels, fontsize=7, loc="upper right", ncols=_legend_columns(len(labels))
        )


def _axis_names(scenario: Scenario, p: int) -> list[str]:
    """The task coordinates' names: the paper's (x, y) for a planar task, else the world's."""
    if p <= 2:
        return ["x", "y"][:p]
    return ["xyz"[a] for a in scenario.robot.task_axes]


def _plot_projection(ax: Axes, log: Log, i: int, j: int, names: list[str]) -> None:
    """The path projected on the plane of task coordinates i and j."""
    x, xd = np.asarray(log["x"]), np.asarray(log["x_d"])
    ax.plot(xd[:, i], xd[:, j], label="desired $X^d$", **DESIRED_STYLE)
    ax.plot(x[:, i], x[:, j], label="end effector $X$", **ACTUAL_STYLE)
    ax.plot(x[0, i], x[0, j], "o", color="C0", ms=4, label="start")
    ax.set_xlabel(f"{names[i]} [m]")
    ax.set_ylabel(f"{names[j]} [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"path in the {names[i]}{names[j]} plane", fontsize=10)
    ax.grid(True, alpha=0.3)


def _plot_joint_positions(ax: Axes, log: Log, scenario: Scenario) -> None:
    """Each joint's position across its range: 2(q − mid)/range, ±1 at the URDF's limits (q/π
    for a joint without limits)."""
    from satfault_drake.robot import RobotModel

    t, q = np.asarray(log["t"]), np.asarray(log["q"])
    _, lower, upper = RobotModel(scenario.robot).joint_limits()
    colors = _joint_colors(q.shape[1])
    passed = []
    for j in range(q.shape[1]):
        lo, hi = float(lower[j]), float(upper[j])
        if math.isfinite(lo) and math.isfinite(hi) and hi > lo:
            y = 2.0 * (q[:, j] - 0.5 * (lo + hi)) / (hi - lo)
            if np.any(np.abs(y) > 1.0):
                passed.append(j + 1)
        else:
            y = q[:, j] / math.pi
        ax.plot(t, y, color=colors[j], lw=1.0, label=f"$q_{{{j + 1}}}$")
    ax.axhline(1.0, label="limits", **LIMIT_STYLE)
    ax.axhline(-1.0, **LIMIT_STYLE)
    ax.set_title("joint positions across their ranges")
    ax.set_ylabel("2(q − mid)/range")
    ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    ax.legend(handles, labels, fontsize=7, loc="lower right", ncols=_legend_columns(len(labels)))
    if passed:
        _note(ax, f"limit passed by joint(s) {', '.join(map(str, passed))}", "upper left")


def _plot_theta(ax: Axes, t: np.ndarray, theta_hat: np.ndarray, theta_true: np.ndarray) -> None:
    """Θ̂ against Θ: entry by entry up to THETA_LEGEND_MAX parameters, else a heat strip of
    (Θ̂_k − Θ_k)/|Θ_k| over t and k."""
    w = theta_hat.shape[1]
    if w <= THETA_LEGEND_MAX:
        for k in range(w):
            c = f"C{k % 10}"
            ax.plot(t, theta_hat[:, k], color=c, lw=1.2, label=f"$\\hat\\Theta_{{{k + 1}}}$")
            if k < len(theta_true):
                ax.axhline(theta_true[k], color=c, lw=1.0, ls="--")
        handles, labels = ax.get_legend_handles_labels()
        handles.append(Line2D([], [], color="0.3", ls="--", lw=1.0))
        labels.append("true Θ (dashed) = " + _fmt_vec([float(f"{v:.4g}") for v in theta_true]))
        ax.legend(handles, labels, fontsize=7, loc="upper right", ncols=_legend_columns(w))
        ax.set_ylabel(r"$\hat\Theta$ (SI units)")
        return
    top = float(np.max(np.abs(theta_true))) if len(theta_true) else 1.0
    scale = np.maximum(np.abs(np.asarray(theta_true, dtype=float)), THETA_FLOOR * top)
    error = (theta_hat[:, : len(scale)] - np.asarray(theta_true)) / scale
    if t.size:
        span = (float(t[0]), float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1e-3)
        image = ax.imshow(
            np.clip(error.T, -1.0, 1.0),
            aspect="auto",
            interpolation="nearest",
            cmap="RdBu_r",
            vmin=-1.0,
            vmax=1.0,
            extent=(span[0], span[1], len(scale) + 0.5, 0.5),
        )
        bar = ax.figure.colorbar(image, ax=ax, pad=0.01, fraction=0.04, aspect=15)
        bar.set_label(r"$(\hat\Theta_k - \Theta_k)/|\Theta_k|$", fontsize=8)
    ax.set_ylabel("parameter k")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    final = np.abs(error[-1]) if error.size else np.zeros(0)
    _note(
        ax,
        f"w = {w} parameters, each's error over its size (white: the true Θ; the colour "
        f"saturates at ±100 %)\nfinal: {int(np.sum(final <= 0.05))} within 5 %, median "
        f"{float(np.median(final)) if final.size else 0:.0%}",
        "lower right",
    )


def fig_quick_look(log: Log, scenario: Scenario, title: str | None = None) -> Figure:
    """Every signal of one run on one page: tracking, torques and limits, ξ, δ̂, Θ̂, V, ‖e‖,
    and the joints against their limits (when the log has q).

    A 3-D task is drawn as its path's three projections and its three coordinates; above
    TORQUE_SI_MAX_JOINTS joints the torques as fractions of their limits; above
    THETA_LEGEND_MAX parameters Θ̂ as a heat strip of its relative errors. δ̂ is drawn
    against the true δ of ``scenario.actuator`` (zero before the fault's onset), Θ̂ against
    the true Θ of the scenario's robot.
    """
    from satfault_drake.laws import law_of
    from satfault_drake.robot import RobotModel
    from satfault_drake.systems.block import Setup

    t = np.asarray(log["t"])
    law = law_of(scenario)
    robot = RobotModel(scenario.robot)
    has = law.signals(Setup(scenario, robot))
    p = np.asarray(log["x"]).shape[1]
    names = _axis_names(scenario, p)
    joints = "q" in log
    if p >= 3:
        fig = _new_figure(17.0, 17.0)
        layout = [
            ["p01", "c0", "e"],
            ["p02", "c1", "V"],
            ["p12", "c2", "q" if joints else "V"],
            ["applied", "cmd", "xi"],
            ["delta", "theta", "theta"],
        ]
    else:
        fig = _new_figure(16.0, 13.0)
        task = ["path", "c1"] if p == 2 else ["c0", "c0"]
        layout = [
            [task[0], "c0", "e"],
            [task[0], task[1], "V"],
            ["applied", "cmd", "xi"],
            ["delta", "theta", "q" if joints else "theta"],
        ]
    ax = fig.subplot_mosaic(layout, width_ratios=[1.0, 1.2, 1.2])
    if p == 2:
        _plot_path(ax["path"], log)
    elif p >= 3:
        for i, j in ((0, 1), (0, 2), (1, 2)):
            _plot_projection(ax[f"p{i}{j}"], log, i, j, names)
        ax["p01"].legend(fontsize=7, loc="best")
    for k in range(min(p, 3)):
        _plot_coordinate(ax[f"c{k}"], log, k, names[k], legend=k == 0)
    ax["c0"].set_title("task coordinates")
    ax[f"c{min(p, 3) - 1}"].set_xlabel("t [s]")

    e = _error_norm(log)
    ax["e"].semilogy(t, np.where(e > 0, e, np.nan), color="C0", lw=1.2)
    ax["e"].set_ylabel("‖e‖ [m]")
    ax["e"].set_title("tracking error norm")
    ax["e"].grid(True, which="both", alpha=0.3)
    if t.size:
        window = min(10.0, float(t[-1] - t[0]) / 3.0)
        tail = t >= t[-1] - window - 1e-9
        _note(
            ax["e"],
            f"final ‖e‖ = {e[-1]:.3g} m\n"
            f"mean over the last {window:.3g} s = {e[tail].mean():.3g} m",
        )

    V = np.asarray(log["V"], dtype=float)
    finite_V = V[np.isfinite(V)]
    ax["V"].set_title("Lyapunov function V" + law.notes.get("V", ""))
    if finite_V.size and np.all(finite_V > 0):
        ax["V"].semilogy(t, V, color="C4", lw=1.2)
        ax["V"].set_ylabel("V (log scale)")
    else:
        ax["V"].plot(t, V, color="C4", lw=1.2)
        ax["V"].set_ylabel("V")
    if finite_V.size < V.size:
        _note(ax["V"], f"V = inf or nan at {V.size - finite_V.size} samples (overflow)")
    elif finite_V.size and finite_V.max() > 1e6 and hasattr(scenario.controller.gains, "K"):
        _note(
            ax["V"],
            f"V reaches {finite_V.max():.1e}: it holds e^(K‖ξ‖) with K = "
            f"{scenario.controller.gains.K:g}, so its scale is the run's own",
        )
    ax["V"].set_xlabel("t [s]")
    ax["V"].grid(True, which="both", alpha=0.3)

    if joints:
        _plot_joint_positions(ax["q"], log, scenario)

    u_max = list(scenario.actuator.u_max)
    cmd, applied = np.asarray(log["tau_cmd"]), np.asarray(log["tau_applied"])
    n = cmd.shape[1]
    _plot_torques_all(ax["applied"], t, applied, applied, u_max, r"$\tau$")
    ax["applied"].set_title(r"applied torque sat$((1 - \delta) \odot \tau^p)$")
    _plot_torques_all(ax["cmd"], t, cmd, applied, u_max, r"$\tau^p$", legend=n <= 4)
    ax["cmd"].set_title(r"commanded torque $\tau^p$")

    xi = np.asarray(log["xi"])
    colors = _joint_colors(xi.shape[1])
    for j in range(xi.shape[1]):
        ax["xi"].plot(t, xi[:, j], color=colors[j], lw=1.0, label=f"$\\xi_{{{j + 1}}}$")
    eq = law.notes.get("xi", "")
    ax["xi"].set_title(f"filter state $\\xi${eq}")
    ax["xi"].set_ylabel(r"$\xi$ [N·m·s]")
    ax["xi"].grid(True, alpha=0.3)
    ax["xi"].legend(fontsize=7, loc="upper right", ncols=_legend_columns(xi.shape[1]))
    if "xi" not in has:
        _note(ax["xi"], f"{law.label or law.name} has no ξ (logged as 0)", "upper left")
    elif "xi_idle" in law.notes and not np.any(xi):
        _note(ax["xi"], law.notes["xi_idle"], "upper left")

    delta_hat = np.asarray(log["delta_hat"])
    onset = scenario.actuator.fault_onset
    for j in range(delta_hat.shape[1]):
        true = np.where(t >= onset, scenario.actuator.delta[j], 0.0)
        ax["delta"].plot(
            t, delta_hat[:, j], color=colors[j], lw=1.2, label=f"$\\hat\\delta_{{{j + 1}}}$"
        )
        ax["delta"].plot(t, true, color=colors[j], lw=1.0, ls="--")
    handles, labels = ax["delta"].get_legend_handles_labels()
    handles.append(Line2D([], [], color="0.3", ls="--", lw=1.0))
    labels.append("true δ (dashed)")
    ax["delta"].set_title(r"fault estimate $\hat\delta$ (18) against the true $\delta$")
    ax["delta"].set_ylabel("loss of effectiveness [–]")
    ax["delta"].set_xlabel("t [s]")
    ax["delta"].grid(True, alpha=0.3)
    ax["delta"].legend(handles, labels, fontsize=7, loc="best", ncols=_legend_columns(len(labels)))
    if "delta_hat" not in has:
        _note(
            ax["delta"],
            f"{law.label or law.name} has no $\\hat\\delta$ (logged as 0)",
            "upper left",
        )

    theta_hat = np.asarray(log["theta_hat"])
    theta_true = robot.theta_true
    _plot_theta(ax["theta"], t, theta_hat, theta_true)
    eq = law.notes.get("theta", "")
    ax["theta"].set_title(f"parameter estimate $\\hat\\Theta$ {eq} against the true $\\Theta$")
    ax["theta"].set_xlabel("t [s]")
    if not ax["theta"].images:  # (no grid over the heat strip)
        ax["theta"].grid(True, alpha=0.3)

    for name in ("applied", "cmd", "xi"):
        ax[name].set_xlabel("t [s]")
    heading = title or f"{scenario.name}: {scenario_caption(scenario)}"
    if scenario.description and title is None:
        heading += f"\n{scenario.description}"
    fig.suptitle(heading)
    return fig


# --------------------------------------------------------------------------------------------
# Block diagrams.


class DiagramRenderError(BadInput):
    """The block diagram could not be rendered (no graphviz ``dot``, or ``dot`` failed)."""


# Drake names the graph, its clusters and its nodes after system ids, which depend on how many
# systems the process has made before; they are renumbered in order of first appearance.
_STRUCTURE_LINE = re.compile(r"^(?:digraph|subgraph)\b|^_?\w+(?::\w+)*\s*(?:\[|->)")
_ID_TOKEN = re.compile(r"(?<![\w])(_|cluster|s)(\d+)")
_DIGEST_COMMENT = "<!-- satfault: graphviz source sha256 {} -->"
_DIGEST_RE = re.compile(rb"<!-- satfault: graphviz source sha256 ([0-9a-f]{64}) -->")
_VERSION_RE = re.compile(rb"<!-- Generated by graphviz version ([^\n]*)")


def _edge_key(line: str) -> tuple[object, ...]:
    # Numbers compare as numbers (s9 before s10); the destination first, as Drake lists inputs.
    src, _, dst = line.partition("->")
    split = [
        tuple(int(x) if x.isdigit() else x for x in re.split(r"(\d+)", part.strip()))
        for part in (dst, src)
    ]
    return tuple(split)


def normalize_graphviz(text: str) -> str:
    """Drake's Graphviz text made reproducible: the same diagram gives the same text.

    Drake names the graph, clusters and nodes after system ids (which count every system the
    process made before) and lists the edges in the order of a map keyed by memory addresses.
    The ids are renumbered 0, 1, ... by first appearance and each run of edges is sorted.
    """
    ids: dict[str, str] = {}

    def renumber(m: re.Match[str]) -> str:
        new = ids.setdefault(m.group(2), str(len(ids)))
        return m.group(1) + new

    lines: list[str] = []
    edges: list[str] = []
    for line in text.splitlines():
        if _STRUCTURE_LINE.match(line):
            line = _ID_TOKEN.sub(renumber, line)
        line = line.rstrip()
        if "->" in line and _STRUCTURE_LINE.match(line):
            edges.append(line)
            continue
        lines.extend(sorted(edges, key=_edge_key))
        edges = []
        lines.append(line)
    lines.extend(sorted(edges, key=_edge_key))
    return "\n".join(lines) + "\n"


def block_diagram_dot(scenario: Scenario) -> str:
    """The Graphviz text of the diagram Drake builds for the scenario (depth 1), normalized."""
    from satfault_drake.diagram import build_diagram

    built = build_diagram(scenario)
    return normalize_graphviz(built.diagram.GetGraphvizString(max_depth=1))


def dot_program() -> str:
    """The path of graphviz's ``dot``; raises :class:`DiagramRenderError` when it is missing."""
    dot = shutil.which("dot")
    if dot is None:
        raise DiagramRenderError(
            "the Graphviz program 'dot' is not on PATH; install Graphviz "
            "(e.g. apt-get install graphviz) to render block diagrams"
        )
    return dot


def render_svg(dot_source: str) -> bytes:
    """Renders Graphviz text to SVG with ``dot``, with the source's sha256 in a comment.

    The same source gives byte-identical SVG with the same graphviz version; the digest lets a
    test tell a stale SVG from one rendered by another graphviz version.
    """
    dot = dot_program()
    try:
        proc = subprocess.run(
            [dot, "-Tsvg"], input=dot_source.encode(), capture_output=True, timeout=120
        )
    except (OSError, subprocess.TimeoutExpired) as e:
        raise DiagramRenderError(f"running {dot} failed: {e}") from None
    if proc.returncode != 0 or not proc.stdout:
        first = (proc.stderr.decode(errors="replace").strip().splitlines() or ["no output"])[0]
        raise DiagramRenderError(f"dot -Tsvg failed (exit {proc.returncode}): {first}")
    svg = proc.stdout
    digest = _DIGEST_COMMENT.format(source_digest(dot_source)).encode()
    head, sep, rest = svg.partition(b"\n")
    if head.startswith(b"<?xml"):
        return head + sep + digest + b"\n" + rest
    return digest + b"\n" + svg


def source_digest(dot_source: str) -> str:
    """The sha256 of Graphviz text, as :func:`render_svg` records it."""
    return hashlib.sha256(dot_source.encode()).hexdigest()


def svg_source_digest(svg: bytes) -> str | None:
    """The source digest recorded in an SVG by :func:`render_svg`, or None."""
    m = _DIGEST_RE.search(svg)
    return m.group(1).decode() if m else None


def svg_graphviz_version(svg: bytes) -> str | None:
    """The graphviz version that rendered an SVG, from its header comment, or None."""
    m = _VERSION_RE.search(svg)
    return m.group(1).decode().strip() if m else None
