"""Sweeps: one run per point of a grid or a random sample over scenario fields, one table row each.

A sweep file (``satfault sweep SWEEP.yaml``) names scenario files, overrides applied to every
run (``set``, the syntax of ``satfault run --set``), and axes: scenario fields with their values.
Every scenario is run at every point. A field is a dotted path; ``actuator.delta[1]`` is one
entry of a list, and a list field given one number sets every entry (``actuator.u_max`` = 25
gives [25, 25]). A text field (``controller.law``, ``controller.sign_function``, ``backend``...)
takes ``choices``. Example::

    name: fault_severity
    scenarios: [fig3_proposed_sat_fault.yaml, fig1_law6_saturation.yaml]
    set: ["duration=10", "limits.max_wall_time=600"]
    axes:
      - {field: actuator.delta, linspace: [0.0, 0.6, 4]}
      - {field: "actuator.u_max[1]", values: [10, 20, 30, 40]}
      - {field: controller.law, choices: [proposed, aux]}
    mode: grid          # or random, with samples and seed (axes then take uniform: [low, high])
    metric: mean_e_tail

The output folder holds ``results.csv`` (one row per run, appended and flushed as each run ends,
so a killed sweep keeps what it finished), ``sweep.yaml`` (the sweep as resolved, headed by the
digest of what determines its rows) and ``heatmap.png``. Running the same sweep on the same
folder again runs only the points not yet in results.csv. Each point's scenario is validated as
``satfault run`` would; a point it refuses is a row with status ``rejected`` and the reason.

Runs go to worker processes (all cores by default, recycled, dying with the sweep) or, with
``scheduler``, to a Dask distributed cluster. The modules, in the order a sweep uses them:

- :mod:`.config`: the sweep file's schema (``SweepConfig``), ``load_sweep``, the axes and points;
- :mod:`.store`: the output folder (checked, locked) and results.csv;
- :mod:`.executors`: ``run_point`` (one run), local worker processes, Dask;
- :mod:`.heatmap`: ``plot_heatmap``, with the fields' and metrics' units;
- :mod:`.montecarlo`: with ``classify``, each run's class, the fraction of each class per
  scenario, and the boundary of ``tracks`` (``plot_boundary``);
- :mod:`.run`: ``run_sweep``, which ties them together.
"""

from satfault_drake.sweep.config import (
    AXIS_KINDS,
    COLOR_SCALES,
    FIXED_COLUMNS,
    MAX_RUNS,
    MAX_SWEEP_BYTES,
    MODES,
    RUN_COLUMNS,
    Axis,
    AxisConfig,
    ClassifyConfig,
    Sweep,
    SweepConfig,
    SweepError,
    VariantConfig,
    load_sweep,
    point_overrides,
    sweep_yaml,
)
from satfault_drake.sweep.executors import TASKS_PER_WORKER, default_workers, run_point
from satfault_drake.sweep.heatmap import STATUS_MARKS, plot_heatmap
from satfault_drake.sweep.montecarlo import CLASSES, class_summary, classify, plot_boundary
from satfault_drake.sweep.run import SweepResult, run_sweep, summary_line
from satfault_drake.sweep.store import HEATMAP_FILE, RESULTS_FILE, SWEEP_FILE, read_results

__all__ = [
    "AXIS_KINDS",
    "CLASSES",
    "COLOR_SCALES",
    "FIXED_COLUMNS",
    "HEATMAP_FILE",
    "MAX_RUNS",
    "MAX_SWEEP_BYTES",
    "MODES",
    "RESULTS_FILE",
    "RUN_COLUMNS",
    "STATUS_MARKS",
    "SWEEP_FILE",
    "TASKS_PER_WORKER",
    "Axis",
    "AxisConfig",
    "ClassifyConfig",
    "Sweep",
    "SweepConfig",
    "SweepError",
    "SweepResult",
    "VariantConfig",
    "class_summary",
    "classify",
    "default_workers",
    "load_sweep",
    "plot_boundary",
    "plot_heatmap",
    "point_overrides",
    "read_results",
    "run_point",
    "run_sweep",
    "summary_line",
    "sweep_yaml",
]
