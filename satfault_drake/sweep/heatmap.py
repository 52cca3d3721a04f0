"""The heat map of a sweep: the chosen metric over the first two axes, one panel per scenario.

The axes and the colour bar carry units: a field's unit is the one its schema comment gives in
brackets (``# Torque limits ū per joint [N m]``), a metric's the one ``simulate.METRIC_UNITS``
declares.
"""

from __future__ import annotations

import functools
import inspect
import math
import re
from typing import Any

import numpy as np

from satfault_drake.scenario import Scenario, _schema_fields
from satfault_drake.sweep.config import Axis, Sweep

# A unit in a schema comment: "[s]", "[rad/s]", "[N m]" (not "[0, 1)" or "[low, high]").
_UNIT_RE = re.compile(r"\[((?:N|m|s|rad|kg|Hz)(?:[ ·/]?(?:N|m|s|rad|kg|Hz)[²³]?)*)\]")


@functools.cache
def _class_units(schema: type) -> dict[str, str]:
    """The unit of each field of a schema class, from the comment above it (where it has one)."""
    try:
        lines = inspect.getsource(schema).splitlines()
    except (OSError, TypeError):  # no source (a compiled class, e.g. Drake's SimulatorConfig)
        return {}
    units: dict[str, str] = {}
    comment: list[str] = []
    for line in lines:
        text = line.strip()
        if text.startswith("#"):
            comment.append(text)
            continue
        m = re.match(r"(\w+)\s*:", text)
        if m and comment:
            unit = _UNIT_RE.search(" ".join(comment))
            if unit:
                units[m.group(1)] = unit.group(1).replace(" ", "·")
        comment = []
    return units


def field_unit(path: str) -> str:
    """The unit of a dotted scenario field ("" when its schema comment gives none)."""
    schema: Any = Scenario
    keys = path.split(".")
    for key in keys[:-1]:
        schema = _schema_fields(schema).get(key) if isinstance(schema, type) else None
    if not isinstance(schema, type):
        return ""
    return _class_units(schema).get(keys[-1], "")


def metric_unit(column: str) -> str:
    """The unit of a results.csv metric column (max_abs_tau_applied_1: N·m)."""
    from satfault_drake.simulate import METRIC_UNITS, METRICS

    if column in METRICS:
        return METRIC_UNITS[column]
    base = re.sub(r"_\d+$", "", column)
    return METRIC_UNITS[base] if base in METRICS and METRICS[base] else ""


def _label(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def axis_label(axis: Axis) -> str:
    """An axis of the heat map: the field and its unit, ``actuator.u_max[1] [N·m]``."""
    return _label(axis.column, field_unit(axis.path))


# The letter marking a run that did not complete.
STATUS_MARKS = {
    "rejected": "R",
    "diverged": "D",
    "singular": "S",
    "wall_clock_limit": "W",
    "stalled": "T",
    "integrator_failure": "I",
    "failed": "F",
}


def _use_log(values: np.ndarray, scale: str) -> bool:
    if scale != "auto":
        return scale == "log"
    return bool(values.size and values.min() > 0 and values.max() / values.min() > 100.0)


def _tick_labels(values: list[Any]) -> list[str]:
    return [v if isinstance(v, str) else "∞" if math.isinf(v) else f"{v:.3g}" for v in values]


def plot_heatmap(sweep: Sweep, rows: list[dict[str, Any]], metric: str | None = None) -> Any:
    """The metric over the first two axes, one panel per scenario.

    Grid mode: a cell per point (the median over any further axes). Random mode: a point per
    run coloured by the metric. A run that did not complete is grey, marked with the letter of
    its status (R rejected, D diverged, S singular, W wall clock, I integrator, F failed).

    Args:
        sweep: The sweep the rows are of.
        rows: Its rows, as :func:`read_results` gives them.
        metric: The column to colour by; None for the sweep's ``metric``.

    Returns:
        A matplotlib Figure.

    Raises:
        KeyError: ``metric`` is not a column of a completed row (the sweep's own metric is
            checked when the sweep is loaded).
    """
    from matplotlib.colors import LogNorm, Normalize

    from satfault_drake.plotting import _new_figure, law_label

    metric = metric or sweep.config.metric
    names = [s.name for s in sweep.scenarios]
    by_scenario: dict[str, list[dict[str, Any]]] = {n: [] for n in names}
    for row in rows:
        if row["scenario"] in by_scenario:
            by_scenario[row["scenario"]].append(row)
    good = np.array(
        [
            r[metric]
            for r in rows
            if r["status"] == "completed" and r.get(metric) is not None and math.isfinite(r[metric])
        ],
        dtype=float,
    )
    log = _use_log(good, sweep.config.color_scale) and bool(good.size) and good.min() > 0
    if good.size:
        lo, hi = float(good.min()), float(good.max())
        if lo == hi:
            lo, hi = (lo / 2, hi * 2) if log else (lo - 0.5, hi + 0.5)
        norm = LogNorm(lo, hi) if log else Normalize(lo, hi)
    else:
        norm = Normalize(0.0, 1.0)
    x_axis = sweep.axes[0]
    y_axis = sweep.axes[1] if len(sweep.axes) > 1 else None
    fig = _new_figure(4.6 * len(names) + 1.2, 4.2)
    panels = fig.subplots(1, len(names), squeeze=False)[0]
    image = None
    for ax, scenario, name in zip(panels, sweep.scenarios, names, strict=True):
        law = law_label(scenario.controller.law)
        if any(a.path == "controller.law" for a in sweep.axes):
            law = "controller.law: on the axis"
        ax.set_title(f"{name}\n{law}", fontsize=9)
        ax.set_xlabel(axis_label(x_axis))
        ax.set_ylabel(axis_label(y_axis) if y_axis else "")
        data = by_scenario[name]
        if sweep.config.mode == "grid":
            image = _grid_panel(ax, sweep, data, metric, norm) or image
        else:
            image = _scatter_panel(ax, sweep, data, metric, norm) or image
    if image is not None:
        fig.colorbar(
            image,
            ax=list(panels),
            label=_label(metric, metric_unit(metric)) + (" (log scale)" if log else ""),
        )
    extra = [a.column for a in sweep.axes[2:]]
    title = f"{sweep.config.name}: {metric}"
    if extra:
        title += f" (median over {', '.join(extra)})"
    marks = sorted({r["status"] for r in rows} - {"completed"})
    if marks:
        title += "; grey: " + ", ".join(f"{STATUS_MARKS.get(s, '?')} = {s}" for s in marks)
    fig.suptitle(title, fontsize=10)
    return fig


def _grid_panel(
    ax: Any, sweep: Sweep, rows: list[dict[str, Any]], metric: str, norm: Any
) -> Any:  # returns the image, or None when nothing completed
    xs = sweep.axes[0].values
    ys = sweep.axes[1].values if len(sweep.axes) > 1 else [0.0]
    cells: dict[tuple[int, int], list[dict[str, Any]]] = {}
    for row in rows:
        i = xs.index(row[sweep.axes[0].column])
        j = ys.index(row[sweep.axes[1].column]) if len(sweep.axes) > 1 else 0
        cells.setdefault((i, j), []).append(row)
    grid = np.full((len(ys), len(xs)), np.nan)
    marks: dict[tuple[int, int], str] = {}
    for (i, j), members in cells.items():
        bad = [r["status"] for r in members if r["status"] != "completed"]
        if bad:
            marks[(i, j)] = "".join(sorted({STATUS_MARKS.get(s, "?") for s in bad}))
        else:
            grid[j, i] = float(np.median([r[metric] for r in members]))
    cmap = _cmap()
    image = ax.pcolormesh(np.ma.masked_invalid(grid), cmap=cmap, norm=norm, edgecolors="white")
    ax.set_xticks(np.arange(len(xs)) + 0.5, _tick_labels(xs))
    ax.set_yticks(np.arange(len(ys)) + 0.5, _tick_labels(ys) if len(sweep.axes) > 1 else [""])
    annotate = len(xs) * len(ys) <= 100
    for j in range(len(ys)):
        for i in range(len(xs)):
            if (i, j) in marks:
                ax.text(i + 0.5, j + 0.5, marks[(i, j)], ha="center", va="center", fontsize=9)
            elif annotate and math.isfinite(grid[j, i]):
                light = norm(grid[j, i]) > 0.6
                ax.text(
                    i + 0.5,
                    j + 0.5,
                    f"{grid[j, i]:.2g}",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="black" if light else "white",
                )
            elif (i, j) not in cells:
                ax.text(i + 0.5, j + 0.5, "·", ha="center", va="center", color="0.5")
    return image if np.isfinite(grid).any() else None


def _scatter_panel(
    ax: Any, sweep: Sweep, rows: list[dict[str, Any]], metric: str, norm: Any
) -> Any:
    def coord(axis: Axis, row: dict[str, Any]) -> float:
        value = row[axis.column]
        return float(axis.values.index(value)) if axis.is_text else float(value)

    def coords(members: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
        x = np.array([coord(sweep.axes[0], r) for r in members], dtype=float)
        if len(sweep.axes) > 1:
            y = np.array([coord(sweep.axes[1], r) for r in members], dtype=float)
        else:
            y = np.zeros(len(members))
        return x, y

    ok = [r for r in rows if r["status"] == "completed"]
    bad = [r for r in rows if r["status"] != "completed"]
    image = None
    if ok:
        x, y = coords(ok)
        c = np.array([r[metric] for r in ok], dtype=float)
        image = ax.scatter(x, y, c=c, cmap=_cmap(), norm=norm, s=36, edgecolors="k", lw=0.3)
    if bad:
        x, y = coords(bad)
        ax.scatter(x, y, c="0.6", marker="s", s=36)
        for xi, yi, r in zip(x, y, bad, strict=True):
            mark = STATUS_MARKS.get(r["status"], "?")
            ax.annotate(mark, (xi, yi), ha="center", va="center", fontsize=6)
    if sweep.axes[0].is_text:
        ax.set_xticks(range(len(sweep.axes[0].values)), sweep.axes[0].values)
    if len(sweep.axes) > 1 and sweep.axes[1].is_text:
        ax.set_yticks(range(len(sweep.axes[1].values)), sweep.axes[1].values)
    if sweep.axes[0].draw == "loguniform":
        ax.set_xscale("log")
    if len(sweep.axes) > 1 and sweep.axes[1].draw == "loguniform":
        ax.set_yscale("log")
    return image


def _cmap() -> Any:
    from matplotlib import colormaps

    return colormaps["viridis"].with_extremes(bad="0.8")
