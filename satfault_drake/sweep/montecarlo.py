"""Monte Carlo studies: each run's class, the fraction of each class per scenario, the boundary
of ``tracks`` in the two most telling coordinates.

A sweep with ``classify`` (:class:`~satfault_drake.sweep.config.ClassifyConfig`) gives each
row a class, from its status and metrics only (so changing a threshold reclassifies the rows
without rerunning them):

- ``stopped``: the run ended early with any status but ``diverged`` (stalled, wall clock,
  singular, integrator failure, failed, rejected); its reason is the row's;
- ``diverged``: the run guard stopped it as diverged, or it completed with its error growing
  (``e_growth_tail`` above ``growth_above``) while neither tracking nor saturated throughout;
- ``tracks``: it completed, with ``mean_e_tail`` below ``tracks_below``;
- ``saturated_throughout``: it completed without tracking, an actuator at its limit in at
  least ``saturated_fraction`` of its tail window's samples (``sat_fraction_tail``);
- ``misses``: it completed, none of the above.

A completed run is classified only when its tail window exists: the run reached its
duration, and the metrics the class reads are numbers; otherwise its class is
``unclassified`` (and the summary counts it so, never as one of the classes above).
:func:`class_summary` gives the fraction of each class per scenario, :func:`plot_boundary`
the figure.
"""

from __future__ import annotations

import itertools
import json
import math
from typing import Any

import numpy as np

from satfault_drake.sweep.config import CLASS_COLUMN, Axis, ClassifyConfig, Sweep

CLASSES = ("tracks", "saturated_throughout", "diverged", "stopped", "misses")
UNCLASSIFIED = "unclassified"
# A completed run reached its duration within this [s] (the simulator's last step lands on it).
END_TOLERANCE_S = 1e-9
# The files a classified sweep writes beside results.csv.
CLASSES_CSV = "classes.csv"
CLASSES_JSON = "classes.json"
BOUNDARY_FILE = "boundary.png"
# The nearest neighbours whose vote draws the boundary (and scores a pair of coordinates).
NEIGHBOURS = 5


def _number(row: dict[str, Any], column: str) -> float | None:
    value = row.get(column)
    if isinstance(value, int | float) and not math.isnan(float(value)):
        return float(value)
    return None


def classify(row: dict[str, Any], cfg: ClassifyConfig, duration: float) -> str:
    """The class of one row (see the module docstring).

    Args:
        row: A row of results.csv (status, t_end and the metrics).
        cfg: The thresholds.
        duration: The run's duration [s] (the scenario's, or the point's if it is an axis).

    Returns:
        One of :data:`CLASSES`, or :data:`UNCLASSIFIED`.

    Raises:
        Nothing.
    """
    status = row.get("status")
    if status == "diverged":
        return "diverged"
    if status != "completed":
        return "stopped"
    t_end = _number(row, "t_end")
    mean_e = _number(row, "mean_e_tail")
    if t_end is None or t_end < duration - END_TOLERANCE_S or mean_e is None:
        return UNCLASSIFIED  # no tail window to judge
    if mean_e < cfg.tracks_below:
        return "tracks"
    saturated = _number(row, "sat_fraction_tail")
    growth = _number(row, "e_growth_tail")
    if saturated is None or growth is None:
        return UNCLASSIFIED
    if saturated >= cfg.saturated_fraction:
        return "saturated_throughout"
    if growth > cfg.growth_above:
        return "diverged"
    return "misses"


def run_duration(sweep: Sweep, row: dict[str, Any]) -> float:
    """The duration of a row's run: the point's, where duration is an axis, else its
    scenario's."""
    for axis in sweep.axes:
        if axis.path == "duration":
            return float(row[axis.column])
    by_name = {s.name: s for s in sweep.scenarios}
    return float(by_name[row["scenario"]].duration)


def add_classes(sweep: Sweep, rows: list[dict[str, Any]]) -> None:
    """Sets each row's ``class`` (nothing for a sweep without ``classify``).

    Args:
        sweep: The sweep.
        rows: Its rows, changed in place.

    Raises:
        Nothing.
    """
    cfg = sweep.config.classify
    if cfg is None:
        return
    for row in rows:
        row[CLASS_COLUMN] = classify(row, cfg, run_duration(sweep, row))


def class_summary(sweep: Sweep, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The fraction of each class per scenario, over its classified rows.

    Args:
        sweep: The sweep (its scenarios, in order).
        rows: Its rows, with their classes (:func:`add_classes`).

    Returns:
        One entry per scenario: ``scenario``, ``law``, ``runs``, ``unclassified`` (a count),
        ``fractions`` (class: fraction of the classified runs, None when there are none) and
        ``stopped_by`` (status: count of the stopped runs).

    Raises:
        Nothing.
    """
    out = []
    for scenario in sweep.scenarios:
        mine = [r for r in rows if r["scenario"] == scenario.name]
        classified = [r for r in mine if r.get(CLASS_COLUMN) in CLASSES]
        counts = {c: sum(r[CLASS_COLUMN] == c for r in classified) for c in CLASSES}
        stopped: dict[str, int] = {}
        for r in classified:
            if r[CLASS_COLUMN] == "stopped":
                stopped[r["status"]] = stopped.get(r["status"], 0) + 1
        law = str(mine[0]["law"]) if mine else scenario.controller.law
        fractions = {c: counts[c] / len(classified) if classified else None for c in CLASSES}
        out.append(
            {
                "scenario": scenario.name,
                "law": law,
                "runs": len(mine),
                "classified": len(classified),
                "unclassified": len(mine) - len(classified),
                "counts": counts,
                "fractions": fractions,
                "stopped_by": dict(sorted(stopped.items())),
            }
        )
    return out


def summary_json(sweep: Sweep, summary: list[dict[str, Any]]) -> str:
    """classes.json: the thresholds and the summary.

    Args:
        sweep: The sweep.
        summary: :func:`class_summary`'s.

    Returns:
        The JSON text.

    Raises:
        Nothing.
    """
    import dataclasses as dc

    cfg = sweep.config.classify
    data = {
        "sweep": sweep.config.name,
        "digest": sweep.digest,
        "points": len(sweep.points),
        "classify": dc.asdict(cfg) if cfg is not None else None,
        "classes": list(CLASSES),
        "scenarios": summary,
    }
    return json.dumps(data, indent=2) + "\n"


def summary_csv(summary: list[dict[str, Any]]) -> str:
    """classes.csv: one row per scenario, the runs, then each class's fraction.

    Args:
        summary: :func:`class_summary`'s.

    Returns:
        The CSV text (an empty cell: no classified run).

    Raises:
        Nothing.
    """
    import csv
    import io

    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["scenario", "law", "runs", "unclassified", *CLASSES, "stopped_by"])
    for entry in summary:
        fractions = [
            "" if entry["fractions"][c] is None else repr(entry["fractions"][c]) for c in CLASSES
        ]
        stopped = "; ".join(f"{k} {v}" for k, v in entry["stopped_by"].items())
        writer.writerow(
            [
                entry["scenario"],
                entry["law"],
                entry["runs"],
                entry["unclassified"],
                *fractions,
                stopped,
            ]
        )
    return buffer.getvalue()


def summary_table(summary: list[dict[str, Any]]) -> str:
    """The summary as a text table, a line per scenario (fractions in percent).

    Args:
        summary: :func:`class_summary`'s.

    Returns:
        The table; a scenario without a classified run says so instead of fractions.

    Raises:
        Nothing.
    """
    heads = ["scenario", "law", "runs", *CLASSES]
    lines = []
    for entry in summary:
        cells = [entry["scenario"], entry["law"], str(entry["runs"])]
        if entry["classified"]:
            cells += [f"{100 * entry['fractions'][c]:.1f} %" for c in CLASSES]
        else:
            cells += ["no classified run"] + [""] * (len(CLASSES) - 1)
        notes = []
        if entry["unclassified"]:
            notes.append(f"{entry['unclassified']} unclassified (no tail window)")
        if entry["stopped_by"]:
            notes.append(
                "stopped: " + ", ".join(f"{v} {k}" for k, v in entry["stopped_by"].items())
            )
        lines.append((cells, "; ".join(notes)))
    widths = [max(len(h), *(len(c[i]) for c, _ in lines)) for i, h in enumerate(heads)]
    text = ["  ".join(h.ljust(w) for h, w in zip(heads, widths, strict=True)).rstrip()]
    for cells, note in lines:
        row = "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()
        text.append(f"{row}  ({note})" if note else row)
    return "\n".join(text)


# --------------------------------------------------------------------------------------------
# The boundary of `tracks`.


def _coordinate(axis: Axis, rows: list[dict[str, Any]]) -> np.ndarray:
    """An axis's values over the rows, scaled to [0, 1] over its range (log for loguniform)."""
    values = np.array([float(r[axis.column]) for r in rows], dtype=float)
    lo, hi = axis.bounds if axis.draw in ("uniform", "loguniform") else (values.min(), values.max())
    if axis.draw == "loguniform":
        values, lo, hi = np.log(values), math.log(lo), math.log(hi)
    return (values - lo) / (hi - lo) if hi > lo else np.zeros_like(values)


def _vote(train: np.ndarray, labels: np.ndarray, at: np.ndarray, skip_self: bool) -> np.ndarray:
    """The fraction of ``tracks`` among each point's NEIGHBOURS nearest training points."""
    d = ((at[:, None, :] - train[None, :, :]) ** 2).sum(axis=2)
    if skip_self:
        np.fill_diagonal(d, np.inf)
    k = min(NEIGHBOURS, train.shape[0] - (1 if skip_self else 0))
    nearest = np.argsort(d, axis=1)[:, :k]
    return np.asarray(labels[nearest].mean(axis=1))


def pair_scores(sweep: Sweep, rows: list[dict[str, Any]]) -> dict[tuple[int, int], float]:
    """How well each pair of numeric axes separates ``tracks`` from the rest: the mean over the
    scenarios with both outcomes of the leave-one-out accuracy of a 5-nearest-neighbour vote in
    those two coordinates (each scaled to [0, 1] over its range).

    Args:
        sweep: The sweep.
        rows: Its classified rows.

    Returns:
        The score per pair of axis indices; empty when no scenario has both outcomes or
        fewer than two numeric axes.

    Raises:
        Nothing.
    """
    numeric = [i for i, a in enumerate(sweep.axes) if not a.is_text]
    scores: dict[tuple[int, int], float] = {}
    for i, j in itertools.combinations(numeric, 2):
        accuracies = []
        for scenario in sweep.scenarios:
            mine = _classified(rows, scenario.name)
            labels = np.array([r[CLASS_COLUMN] == "tracks" for r in mine], dtype=float)
            if len(mine) <= NEIGHBOURS or labels.min() == labels.max():
                continue
            x = np.column_stack([_coordinate(sweep.axes[k], mine) for k in (i, j)])
            guess = _vote(x, labels, x, skip_self=True) > 0.5
            accuracies.append(float((guess == labels.astype(bool)).mean()))
        if accuracies:
            scores[(i, j)] = float(np.mean(accuracies))
    return scores


def _classified(rows: list[dict[str, Any]], scenario: str) -> list[dict[str, Any]]:
    return [r for r in rows if r["scenario"] == scenario and r.get(CLASS_COLUMN) in CLASSES]


MARKERS = {
    "tracks": ("o", "tab:green"),
    "saturated_throughout": ("s", "tab:orange"),
    "diverged": ("x", "tab:red"),
    "stopped": ("^", "tab:purple"),
    "misses": ("D", "tab:gray"),
}


def plot_boundary(sweep: Sweep, rows: list[dict[str, Any]]) -> Any:
    """Each run's class in the two most telling coordinates (:func:`pair_scores`; the first
    two numeric axes when no pair can be scored), one panel per scenario, and the boundary of
    ``tracks`` (where the 5-nearest-neighbour vote is one half), the number of runs on each.

    Args:
        sweep: A sweep with ``classify``.
        rows: Its classified rows.

    Returns:
        A matplotlib Figure.

    Raises:
        ValueError: The sweep has fewer than two numeric axes.
    """
    from satfault_drake.plotting import _new_figure, law_label
    from satfault_drake.sweep.heatmap import axis_label

    numeric = [i for i, a in enumerate(sweep.axes) if not a.is_text]
    if len(numeric) < 2:
        raise ValueError("the boundary figure needs two numeric axes")
    scores = pair_scores(sweep, rows)
    if scores:
        (i, j), score = max(scores.items(), key=lambda item: (item[1], -item[0][0], -item[0][1]))
        rule = (
            f"coordinates: the pair whose {NEIGHBOURS}-nearest-neighbour vote best separates "
            f"tracks from the rest (leave-one-out accuracy {score:.2f})"
        )
    else:
        (i, j), rule = (numeric[0], numeric[1]), "coordinates: the first two axes (no pair scored)"
    ax_x, ax_y = sweep.axes[i], sweep.axes[j]
    names = [s.name for s in sweep.scenarios]
    fig = _new_figure(4.4 * len(names) + 1.0, 4.4)
    panels = fig.subplots(1, len(names), squeeze=False)[0]
    grid = np.linspace(0.0, 1.0, 81)
    gx, gy = np.meshgrid(grid, grid)
    for ax, scenario in zip(panels, sweep.scenarios, strict=True):
        mine = _classified(rows, scenario.name)
        ax.set_title(
            f"{scenario.name}\n{law_label(scenario.controller.law)}, {len(mine)} runs", fontsize=9
        )
        ax.set_xlabel(axis_label(ax_x))
        ax.set_ylabel(axis_label(ax_y))
        if not mine:
            continue
        xs = np.array([float(r[ax_x.column]) for r in mine])
        ys = np.array([float(r[ax_y.column]) for r in mine])
        labels = np.array([r[CLASS_COLUMN] == "tracks" for r in mine], dtype=float)
        if ax_x.draw in ("uniform", "loguniform"):
            ax.set_xlim(*ax_x.bounds)
        if ax_y.draw in ("uniform", "loguniform"):
            ax.set_ylim(*ax_y.bounds)
        if labels.min() == labels.max() or len(mine) <= NEIGHBOURS:
            why = "every run tracks" if labels.min() == 1 else "no run tracks"
            if labels.min() != labels.max():
                why = f"{len(mine)} runs are too few"
            ax.text(
                0.5, 0.02, f"no boundary: {why}", transform=ax.transAxes, ha="center",
                fontsize=8, color="0.3",
            )  # fmt: skip
        else:
            x = np.column_stack([_coordinate(ax_x, mine), _coordinate(ax_y, mine)])
            vote = _vote(x, labels, np.column_stack([gx.ravel(), gy.ravel()]), skip_self=False)
            px, py = _from_unit(ax_x, xs, gx), _from_unit(ax_y, ys, gy)
            field = vote.reshape(gx.shape)
            ax.contourf(px, py, field, levels=[0.5, 1.01], colors=["tab:green"], alpha=0.12)
            ax.contour(px, py, field, levels=[0.5], colors=["tab:green"], linewidths=1.2)
        for name, (marker, color) in MARKERS.items():
            chosen = [k for k, r in enumerate(mine) if r[CLASS_COLUMN] == name]
            if chosen:
                ax.scatter(
                    xs[chosen], ys[chosen], marker=marker, c=color, s=22, lw=0.8,
                    label=f"{name} ({len(chosen)})",
                )  # fmt: skip
        ax.legend(fontsize=7, loc="best")
        if ax_x.draw == "loguniform":
            ax.set_xscale("log")
        if ax_y.draw == "loguniform":
            ax.set_yscale("log")
    points = len({r["point"] for r in rows})
    fig.suptitle(
        f"{sweep.config.name}: {points} points per law; boundary of tracks (shaded: the vote "
        f"of the {NEIGHBOURS} nearest runs says tracks)\n{rule}",
        fontsize=9,
    )
    return fig


def _from_unit(axis: Axis, values: np.ndarray, unit: np.ndarray) -> np.ndarray:
    """Coordinates in [0, 1] (:func:`_coordinate`'s) back in the axis's own values."""
    if axis.draw == "loguniform":
        lo, hi = (math.log(b) for b in axis.bounds)
        return np.asarray(np.exp(lo + unit * (hi - lo)))
    lo, hi = axis.bounds if axis.draw == "uniform" else (values.min(), values.max())
    return np.asarray(lo + unit * (hi - lo))
