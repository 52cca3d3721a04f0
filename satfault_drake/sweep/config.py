"""The sweep file: its schema (``SweepConfig``, every field commented), loading and checking it.

``load_sweep`` reads a sweep file with ``yaml_load_typed`` (as a scenario), loads and validates
every scenario with ``set`` applied, resolves the axes and expands the points. Every error is
a one-line :class:`SweepError` naming the field. An axis's values reach a run as overrides in
the language of ``satfault run --set`` (``actuator.u_max[1]`` one entry, a number for a list
field every entry), applied by the scenario loader.
"""

# No `from __future__ import annotations` here: yaml_load_typed reads the fields' real types.

import dataclasses as dc
import functools
import hashlib
import itertools
import json
import math
import re
import typing
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from satfault_drake.files import (
    BadInput,
    excerpt,
    not_allowed,
    one_line,
    parse_set,
    read_yaml_file,
    refuse_unsafe_yaml,
    scenario_file,
)
from satfault_drake.scenario import (
    Scenario,
    ScenarioError,
    _optional_of,
    _schema_fields,
    dump_scenario,
    load_scenario,
    read_typed_yaml,
    split_field,
)

MODES = ("grid", "random")
COLOR_SCALES = ("auto", "linear", "log")
AXIS_KINDS = ("values", "linspace", "geomspace", "uniform", "loguniform", "choices")
# At most this many runs in one sweep (points times scenarios): a guard against a typo'd count.
MAX_RUNS = 1_000_000
# The random mode's seeds: numpy's generator takes any integer >= 0; a 64-bit one is ample.
MAX_SEED = 2**63 - 1
# A sweep file larger than this is refused before it is parsed (sweep files are a few lines).
MAX_SWEEP_BYTES = 256 * 1024
# The first line of the output folder's sweep.yaml: the digest of what determines the rows.
DIGEST_PREFIX = "# sweep digest: "
# The columns of results.csv: these, one per axis, the run's, then the flattened metrics. A run
# stopped by Ctrl-C (status `interrupted`) is never written, so a resumed sweep reruns it.
FIXED_COLUMNS = ("point", "scenario", "law")
RUN_COLUMNS = ("status", "reason", "t_end", "wall_s", "build_s", "warnings")
# The column of a sweep with `classify`: each run's class (satfault_drake/sweep/montecarlo.py).
CLASS_COLUMN = "class"


class SweepError(BadInput):
    """A sweep that cannot run; the message is one line naming the field."""


@dc.dataclass
class AxisConfig:
    """One axis: a scenario field and its values, given in exactly one of the forms below."""

    # The scenario field, a dotted path: `actuator.u_max` (a list field given one number sets
    # every entry) or `actuator.delta[1]` (one entry of the list), as `satfault run --set`.
    field: str = ""
    # The values, as listed.
    values: list[float] = dc.field(default_factory=list)
    # [start, stop, count]: count values evenly spaced from start to stop (both included).
    linspace: list[float] = dc.field(default_factory=list)
    # [start, stop, count]: count values evenly spaced on a log scale (start, stop > 0).
    geomspace: list[float] = dc.field(default_factory=list)
    # [low, high]: random mode only, drawn uniformly in [low, high).
    uniform: list[float] = dc.field(default_factory=list)
    # [low, high]: random mode only, drawn uniformly in log between low > 0 and high.
    loguniform: list[float] = dc.field(default_factory=list)
    # The values of a text field (controller.law, controller.sign_function, backend, ...), as
    # listed; in random mode a draw picks one. Each is checked when its point runs (a value the
    # field does not allow is a `rejected` row).
    choices: list[str] = dc.field(default_factory=list)


@dc.dataclass
class VariantConfig:
    """A scenario file run with overrides of its own, under a name of its own: the same arm and
    path under another law, say, side by side with the file itself."""

    # The name of the variant's runs (the `scenario` column, a panel of the figures).
    name: str = ""
    # The scenario file, as in `scenarios` (relative to the sweep file, or a bundled name).
    scenario: str = ""
    # Overrides of this variant only, applied after the sweep's `set` (the same syntax), e.g.
    # "controller.law=aux".
    set: list[str] = dc.field(default_factory=list)


@dc.dataclass
class ClassifyConfig:
    """How each run is classified (the column `class`), in this order of precedence:
    `stopped` (any status but completed and diverged; the reason is the row's), `diverged`
    (the run guard stopped it as diverged), then for a completed run: `tracks`,
    `saturated_throughout`, `diverged` (the error grows), else `misses`."""

    # A completed run `tracks` when mean ‖e‖ over its tail window (the metric mean_e_tail: the
    # last 10 s, or the last third of a shorter run) is below this [m].
    tracks_below: float = 1e-3
    # A completed run that does not track is `saturated_throughout` when at least this
    # fraction of its tail window's log samples has an actuator at its limit ±ū (the metric
    # sat_fraction_tail; 1: every sample).
    saturated_fraction: float = 1.0
    # A completed run that neither tracks nor stays saturated has `diverged` when mean ‖e‖
    # over the second half of its tail window is more than this many times that over the
    # first half (the metric e_growth_tail).
    growth_above: float = 2.0


@dc.dataclass
class SweepConfig:
    # A short name, used in the default output folder and the figure title.
    name: str = "sweep"
    # One line saying what the sweep shows.
    description: str = ""
    # Scenario files, relative to the sweep file; each runs at every point.
    scenarios: list[str] = dc.field(default_factory=list)
    # Further scenarios: a scenario file with overrides of its own, under its own name
    # (VariantConfig); each runs at every point, after `scenarios`.
    variants: list[VariantConfig] = dc.field(default_factory=list)
    # Overrides applied to every run, "FIELD=VALUE" with the value in YAML (as `satfault run
    # --set`), e.g. "duration=10", "limits.max_wall_time=600" or "actuator.u_max[1]=20".
    set: list[str] = dc.field(default_factory=list)
    axes: list[AxisConfig] = dc.field(default_factory=list)
    # `grid`: every combination of the axes' values (the first axis varies slowest);
    # `random`: `samples` points, each axis drawn independently (uniform, loguniform, or one
    # of its listed values), reproducibly from `seed`.
    mode: str = "grid"
    samples: int = 0
    seed: int = 0
    # The metric of the heat map: a column of results.csv from the run's summary metrics
    # (mean_e_tail, max_e, rms_e, ..., max_abs_tau_applied_0 for a per-joint one).
    metric: str = "mean_e_tail"
    # Colour scale of the heat map: `log`, `linear`, or `auto` (log when the metric spans more
    # than two decades).
    color_scale: str = "auto"
    # Classify each run (a column `class` in results.csv, the fraction of each class per
    # scenario in classes.csv and classes.json, and the figure boundary.png); absent: no
    # classes. See ClassifyConfig.
    classify: ClassifyConfig | None = None


@dc.dataclass
class Axis:
    """A resolved axis: the field's path, the list entry (or None) and its values."""

    column: str
    path: str
    index: int | None
    is_int: bool
    values: list[Any]  # grid values, or the values a random draw picks from (str if is_text)
    draw: str = "choice"  # random mode: choice, uniform or loguniform
    bounds: tuple[float, float] = (0.0, 0.0)
    is_text: bool = False  # a text field, its values the `choices`

    def value(self, cell: Any) -> Any:
        """A value of this axis as a point holds it: str for a text field, float otherwise."""
        return str(cell) if self.is_text else float(cell)


@dc.dataclass
class Sweep:
    """A loaded and checked sweep: its scenarios (``set`` applied), axes, points and digest."""

    config: SweepConfig
    source: Path | None
    scenario_files: list[Path]
    scenarios: list[Scenario]
    axes: list[Axis]
    points: list[tuple[Any, ...]]  # a float per numeric axis, a str per text axis
    metric_columns: list[str]
    digest: str

    @property
    def columns(self) -> list[str]:
        """The columns of results.csv."""
        return [
            *FIXED_COLUMNS,
            *(a.column for a in self.axes),
            *RUN_COLUMNS,
            *([CLASS_COLUMN] if self.config.classify is not None else []),
            *self.metric_columns,
        ]

    @property
    def num_runs(self) -> int:
        return len(self.points) * len(self.scenarios)


def _err(field: str, value: Any, allowed: str) -> SweepError:
    return SweepError(not_allowed(field, value, allowed))


# --------------------------------------------------------------------------------------------
# Loading.


def _leaf_type(path: str, where: str) -> Any:
    """The schema type of a dotted scenario field; SweepError naming ``where`` if none."""
    schema: Any = Scenario
    done: list[str] = []
    for key in path.split("."):
        fields = _schema_fields(schema) if isinstance(schema, type) else {}
        if key not in fields:
            parent = ".".join(done) or "a scenario"
            allowed = ", ".join(fields) if fields else "none (it is not a mapping)"
            raise SweepError(
                f"{where}: {excerpt(path)} is not a scenario field ({excerpt(key)} is not a "
                f"field of {parent}; allowed there: {allowed})"
            )
        schema = _optional_of(fields[key])  # an optional section: its dataclass
        done.append(key)
    return schema


def _numeric_kind(tp: Any) -> tuple[bool, bool] | None:
    """(is a list, is an integer) of a numeric field's type, or None if not numeric."""
    if typing.get_origin(tp) is list:
        (item,) = typing.get_args(tp)
        return (True, item is int) if item in (float, int) else None
    return (False, tp is int) if tp in (float, int) else None


def _get_field(scenario: Scenario, path: str) -> Any:
    node: Any = scenario
    for key in path.split("."):
        node = getattr(node, key)
    return node


def _finite_pair(where: str, value: list[float], positive: bool) -> tuple[float, float]:
    ok = len(value) == 2 and all(math.isfinite(v) for v in value) and value[0] < value[1]
    if ok and positive:
        ok = value[0] > 0
    if not ok:
        need = "0 < low < high" if positive else "low < high, both finite"
        raise _err(where, value, f"expected [low, high] with {need}")
    return float(value[0]), float(value[1])


def _spaced(where: str, value: list[float], geometric: bool) -> list[float]:
    ok = len(value) == 3 and all(math.isfinite(v) for v in value)
    ok = ok and float(value[2]).is_integer() and value[2] >= 1
    if ok and geometric:
        ok = value[0] > 0 and value[1] > 0
    if not ok:
        need = "start, stop > 0" if geometric else "start and stop finite"
        need += ", count an integer >= 1"
        raise _err(where, value, f"expected [start, stop, count] with {need}")
    if value[2] > MAX_RUNS:  # checked before the values are made
        raise _err(where, value, f"count at most {MAX_RUNS} (at most {MAX_RUNS} runs in a sweep)")
    space = np.geomspace if geometric else np.linspace
    return [float(v) for v in space(value[0], value[1], int(value[2]))]


def _resolve_axis(i: int, cfg: AxisConfig, mode: str, scenarios: list[Scenario]) -> Axis:
    where = f"axes[{i}]"
    if not cfg.field:
        raise SweepError(
            f"{where}.field: missing; expected a scenario field such as actuator.u_max or "
            "actuator.delta[1]"
        )
    split = split_field(cfg.field)
    if split is None:
        raise _err(f"{where}.field", cfg.field, "expected a field path, e.g. actuator.delta[1]")
    path, index = split
    leaf = _leaf_type(path, f"{where}.field")
    is_text = leaf is str
    kind = (False, False) if is_text else _numeric_kind(leaf)
    if kind is None:
        raise _err(
            f"{where}.field",
            cfg.field,
            "only a number, a list of numbers or a text field (with choices) can be swept",
        )
    is_list, is_int = kind
    if index is not None and not is_list:
        what = "a text field" if is_text else "a number"
        raise _err(f"{where}.field", cfg.field, f"{path} is {what}, not a list to index")
    if index is not None:
        for scenario in scenarios:
            n = len(_get_field(scenario, path))
            if index >= n:
                raise _err(
                    f"{where}.field",
                    cfg.field,
                    f"{path} has {n} entries in scenario {scenario.name} (index 0..{n - 1})",
                )
    given = [k for k in AXIS_KINDS if getattr(cfg, k)]
    if len(given) != 1:
        raise SweepError(
            f"{where}: give exactly one of {', '.join(AXIS_KINDS)} (got "
            f"{', '.join(given) if given else 'none'})"
        )
    (form,) = given
    raw = getattr(cfg, form)
    if is_text != (form == "choices"):
        if is_text:
            allowed = f"{path} is a text field; give its values as choices: [...]"
        else:
            allowed = f"choices are for a text field; {path} takes numbers (values, linspace...)"
        raise _err(f"{where}.{form}", raw, allowed)
    if len(raw) > MAX_RUNS:
        raise _err(f"{where}.{form}", raw, f"at most {MAX_RUNS} values (runs in a sweep)")
    axis = Axis(
        column=cfg.field.strip(), path=path, index=index, is_int=is_int, values=[], is_text=is_text
    )
    if form == "choices":
        if any(not v.strip() for v in raw) or len(set(raw)) != len(raw):
            raise _err(f"{where}.choices", raw, "non-empty texts, each once")
        axis.values = list(raw)
    elif form == "values":
        if any(math.isnan(v) for v in raw):
            raise _err(f"{where}.values", raw, "numbers (.inf allowed, not .nan)")
        axis.values = [float(v) for v in raw]
    elif form in ("linspace", "geomspace"):
        axis.values = _spaced(f"{where}.{form}", raw, form == "geomspace")
    else:
        if mode != "random":
            raise SweepError(
                f"{where}.{form}: only in mode random (a grid needs values, linspace or geomspace)"
            )
        axis.draw = form
        axis.bounds = _finite_pair(f"{where}.{form}", raw, form == "loguniform")
    if is_int:
        bad = [v for v in axis.values if not float(v).is_integer()]
        if bad or form in ("uniform", "loguniform"):
            raise _err(f"{where}", cfg.field, f"{path} takes integers; give integer values")
    return axis


def _points(cfg: SweepConfig, axes: list[Axis]) -> list[tuple[Any, ...]]:
    if cfg.mode == "grid":
        return [tuple(p) for p in itertools.product(*(a.values for a in axes))]
    # One row of draws per point, in point order: the first N points of a sample are the
    # points of the same sweep with samples N (a smaller study is the start of a larger one).
    draws = np.random.default_rng(cfg.seed).random((cfg.samples, len(axes)))
    points = []
    for row in draws:
        point = []
        for a, u in zip(axes, row, strict=True):
            lo, hi = a.bounds
            if a.draw == "uniform":
                point.append(float(lo + (hi - lo) * u))
            elif a.draw == "loguniform":
                point.append(float(np.exp(np.log(lo) + (np.log(hi) - np.log(lo)) * u)))
            else:
                point.append(a.value(a.values[min(int(u * len(a.values)), len(a.values) - 1)]))
        points.append(tuple(point))
    return points


def flatten_metrics(metrics: dict[str, Any]) -> dict[str, Any]:
    """Per-joint lists become one column per entry: max_abs_tau_applied -> ..._0, ..._1."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        if isinstance(value, list | tuple):
            for j, v in enumerate(value):
                out[f"{key}_{j}"] = v
        else:
            out[key] = value
    return out


def metric_columns(scenario: Scenario) -> list[str]:
    """The flattened metric names of a run of this scenario, from ``simulate.METRICS``."""
    from satfault_drake.simulate import metric_columns as columns

    return columns(len(scenario.initial.q), len(scenario.initial.theta_hat))


def _digest(scenarios: list[Scenario], axes: list[Axis], points: list[tuple[Any, ...]]) -> str:
    """The digest of what determines the rows: the resolved scenarios, the fields, the points."""
    content = {
        "scenarios": [dump_scenario(s) for s in scenarios],
        "axes": [[a.column, a.path, a.index] for a in axes],
        "points": [[repr(v) for v in p] for p in points],
    }
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def _check_text(filename: str | Path | None, data: str | None) -> None:
    """Refuses an oversized sweep file, bytes that are not UTF-8 and YAML aliases, early."""
    if filename is not None:
        path = Path(filename)
        if path.is_file():  # otherwise read_typed_yaml says so
            if path.stat().st_size > MAX_SWEEP_BYTES:
                raise SweepError(
                    f"{filename}: {path.stat().st_size} bytes is not allowed; a sweep file of "
                    f"at most {MAX_SWEEP_BYTES} bytes"
                )
            read_yaml_file(path, str(filename), SweepError)
        return
    text = typing.cast(str, data)
    if len(text.encode("utf-8", "replace")) > MAX_SWEEP_BYTES:
        raise SweepError(f"sweep: more than {MAX_SWEEP_BYTES} bytes is not allowed")
    refuse_unsafe_yaml(text, "sweep", SweepError)


def load_sweep(
    filename: str | Path | None = None,
    *,
    data: str | None = None,
    samples: int | None = None,
    extra_set: Sequence[str] = (),
) -> Sweep:
    """Loads and checks a sweep file (or YAML text).

    Scenario files are relative to the sweep file (to the working folder for ``data``), or the
    names of bundled scenarios. Every scenario is loaded and validated with ``set`` applied;
    the points' own values are validated only when they run (a refused point is a
    ``rejected`` row).

    Args:
        filename: The sweep file, or a bundled sweep's name; None with ``data``.
        data: The sweep as YAML text, in place of a file.
        samples: A random sweep's first ``samples`` points only (at most its own
            ``samples``): a smaller version of the study, whose points are the study's first.
        extra_set: ``FIELD=VALUE`` items applied after the file's ``set`` (``satfault sweep
            --set``); they become part of the sweep's ``set``, so its sweep.yaml and digest
            hold them.

    Returns:
        The sweep: its scenarios, axes, points and digest.

    Raises:
        SweepError: Bad input, in one line naming the field.
    """
    if filename is not None:
        filename = scenario_file(filename) or filename  # a file, or a bundled sweep's name
    _check_text(filename, data)
    try:
        cfg, base_dir = read_typed_yaml(SweepConfig, filename, data, "sweep")
    except ScenarioError as e:
        raise SweepError(one_line(e, 300)) from None

    if not re.fullmatch(r"[\w.+-]{1,100}", cfg.name):
        raise _err(
            "name", cfg.name, "1 to 100 letters, digits and _ . + - only (it names the folder)"
        )
    if cfg.mode not in MODES:
        raise _err("mode", cfg.mode, f"allowed: {', '.join(MODES)}")
    if cfg.mode == "random" and cfg.samples < 1:
        raise _err("samples", cfg.samples, "mode random needs samples >= 1")
    if cfg.mode == "random" and cfg.samples > MAX_RUNS:
        raise _err("samples", cfg.samples, f"at most {MAX_RUNS} runs in one sweep")
    if not 0 <= cfg.seed <= MAX_SEED:
        raise _err("seed", cfg.seed, f"an integer in [0, {MAX_SEED}] (2^63 - 1)")
    if cfg.mode == "grid" and cfg.samples != 0:
        raise _err("samples", cfg.samples, "only for mode random (a grid runs every combination)")
    if samples is not None:
        if cfg.mode != "random":
            raise _err("--samples", samples, "only for a sweep of mode random")
        if not 1 <= samples <= cfg.samples:
            raise _err("--samples", samples, f"an integer in [1, {cfg.samples}] (the sweep's)")
        cfg.samples = samples
    if cfg.classify is not None:
        _check_classify(cfg.classify)
    if cfg.color_scale not in COLOR_SCALES:
        raise _err("color_scale", cfg.color_scale, f"allowed: {', '.join(COLOR_SCALES)}")
    if not cfg.scenarios:
        raise SweepError("scenarios: missing; expected a list of scenario files")
    if not cfg.axes:
        raise SweepError("axes: missing; expected at least one {field, values | linspace | ...}")
    given = len(cfg.set)
    cfg = dc.replace(cfg, set=[*cfg.set, *extra_set])
    try:
        overrides = parse_set(cfg.set, lambda i: f"set[{i}]" if i < given else "--set")
    except BadInput as e:
        raise SweepError(str(e)) from None
    files, scenarios = [], []
    entries: list[tuple[str, str, list[tuple[str, Any]]]] = [
        (f"scenarios[{i}]", name, []) for i, name in enumerate(cfg.scenarios)
    ]
    for i, variant in enumerate(cfg.variants):
        where = f"variants[{i}]"
        if not variant.scenario:
            raise SweepError(f"{where}.scenario: missing; expected a scenario file")
        if not re.fullmatch(r"[\w.+-]{1,100}", variant.name):
            raise _err(f"{where}.name", variant.name, "1 to 100 letters, digits and _ . + - only")
        try:
            own = parse_set(variant.set, functools.partial("{}.set[{}]".format, where))
        except BadInput as e:
            raise SweepError(str(e)) from None
        entries.append((where, variant.scenario, [*own.items(), ("name", variant.name)]))
    for where, name, own_overrides in entries:
        file = (base_dir / name).resolve()
        if not file.is_file():  # a bundled scenario's name, as on the command line
            bundled = scenario_file(name) if Path(name).name == name else None
            if bundled is None:
                raise _err(
                    where if where.startswith("scenarios") else f"{where}.scenario", name,
                    f"no such scenario file ({one_line(file, 200)}), nor a bundled scenario",
                )  # fmt: skip
            file = bundled.resolve()
        try:
            scenario = load_scenario(file, overrides={**overrides, **dict(own_overrides)})
        except ScenarioError as e:
            with_set = " with set" if overrides or own_overrides else ""
            raise SweepError(f"{where} ({one_line(name, 100)}{with_set}): {e}") from None
        files.append(file)
        scenarios.append(scenario)
    names = [s.name for s in scenarios]
    for i, name in enumerate(names):
        if names.index(name) != i:
            raise _err(entries[i][0], entries[i][1], f"a second scenario named {name!r}")
    axes = [_resolve_axis(i, a, cfg.mode, scenarios) for i, a in enumerate(cfg.axes)]
    columns = [a.column for a in axes]
    for i, column in enumerate(columns):
        if columns.index(column) != i:
            raise _err(f"axes[{i}].field", column, "already an axis")
    total = math.prod(len(a.values) for a in axes) if cfg.mode == "grid" else cfg.samples
    if total * len(scenarios) > MAX_RUNS:
        raise _err("axes", f"{total} points", f"at most {MAX_RUNS} runs in one sweep")
    metrics = metric_columns(scenarios[0])
    for scenario in scenarios[1:]:
        if metric_columns(scenario) != metrics:
            raise SweepError(
                f"scenarios: {scenario.name} has other metric columns than {scenarios[0].name} "
                "(another number of joints or parameters); sweep them separately"
            )
    scalar = [c for c in metrics if c != "tail_s"]
    if cfg.metric not in metrics:
        raise _err("metric", cfg.metric, f"allowed: {', '.join(scalar)}")
    if cfg.classify is not None:
        for scenario in scenarios:
            _check_tail(scenario)
    points = _points(cfg, axes)
    return Sweep(
        config=cfg,
        source=Path(filename).resolve() if filename is not None else None,
        scenario_files=files,
        scenarios=scenarios,
        axes=axes,
        points=points,
        metric_columns=metrics,
        digest=_digest(scenarios, axes, points),
    )


# A class needs this many log samples in a run's tail window (two in each half, for the
# error's growth).
MIN_TAIL_SAMPLES = 4


def _check_classify(cfg: ClassifyConfig) -> None:
    if not (math.isfinite(cfg.tracks_below) and cfg.tracks_below > 0):
        raise _err("classify.tracks_below", cfg.tracks_below, "a finite number > 0 [m]")
    if not 0 < cfg.saturated_fraction <= 1:
        raise _err("classify.saturated_fraction", cfg.saturated_fraction, "a number in (0, 1]")
    if not (math.isfinite(cfg.growth_above) and cfg.growth_above > 1):
        raise _err("classify.growth_above", cfg.growth_above, "a finite number > 1")


def _check_tail(scenario: Scenario) -> None:
    """A scenario whose tail window holds too few log samples to classify a run: refused."""
    from satfault_drake.simulate import tail_window

    samples = tail_window(scenario.duration) / scenario.log_period
    if samples < MIN_TAIL_SAMPLES:
        raise SweepError(
            f"classify: scenario {scenario.name}'s tail window ({tail_window(scenario.duration):g}"
            f" s of duration {scenario.duration:g} s) holds {samples:.3g} log samples of "
            f"log_period {scenario.log_period:g} s; a class needs at least {MIN_TAIL_SAMPLES} "
            "(a longer duration or a shorter log_period)"
        )


def point_overrides(sweep: Sweep, values: Iterable[Any]) -> dict[str, Any]:
    """The overrides of one point, in the language of ``satfault run --set``.

    ``{"actuator.u_max": 12.0, "actuator.delta[1]": 0.45}``: a number for a list field sets
    every entry, ``[i]`` one entry; ``load_scenario`` applies them in order, so two axes on
    entries of one list combine.

    Args:
        sweep: The sweep.
        values: The point's value on each axis, in the axes' order.

    Returns:
        The dotted field paths and their values.

    Raises:
        ValueError: ``values`` has not one value per axis.
    """
    out: dict[str, Any] = {}
    for axis, value in zip(sweep.axes, values, strict=True):
        out[axis.column] = value if axis.is_text else int(value) if axis.is_int else float(value)
    return out


def sweep_yaml(sweep: Sweep) -> str:
    """The sweep as resolved (scenario files by absolute path), headed by its digest.

    Args:
        sweep: The loaded sweep.

    Returns:
        The YAML text of ``sweep.yaml``, which reruns the sweep.

    Raises:
        Nothing.
    """
    cfg = sweep.config
    axes = []
    for a, given in zip(sweep.axes, cfg.axes, strict=True):
        entry: dict[str, Any] = {"field": a.column}
        for kind in AXIS_KINDS:
            if getattr(given, kind):
                raw = getattr(given, kind)
                entry[kind] = list(raw) if kind == "choices" else [float(v) for v in raw]
        axes.append(entry)
    data = {
        "name": cfg.name,
        "description": cfg.description,
        "scenarios": [str(f) for f in sweep.scenario_files[: len(cfg.scenarios)]],
        "variants": [
            {"name": v.name, "scenario": str(f), "set": list(v.set)}
            for v, f in zip(cfg.variants, sweep.scenario_files[len(cfg.scenarios) :], strict=True)
        ],
        "set": list(cfg.set),
        "axes": axes,
        "mode": cfg.mode,
        "samples": cfg.samples,
        "seed": cfg.seed,
        "metric": cfg.metric,
        "color_scale": cfg.color_scale,
    }
    if cfg.classify is not None:
        data["classify"] = dc.asdict(cfg.classify)
    body: str = yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=100)
    return (
        f"{DIGEST_PREFIX}{sweep.digest}\n"
        f"# {sweep.num_runs} runs: {len(sweep.points)} points x {len(sweep.scenarios)} "
        "scenarios; rerun with: satfault sweep THIS_FILE --out THIS_FOLDER\n" + body
    )
