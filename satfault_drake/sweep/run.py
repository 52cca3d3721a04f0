"""Running a sweep: the folder checked and locked, the pending points run, the table and the
heat map written; ``run_sweep`` is what ``satfault sweep`` calls."""

from __future__ import annotations

import dataclasses as dc
import os
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from satfault_drake.files import (
    INNER_NAME_BYTES,
    ProgressBar,
    resolve_output,
    signals_as_interrupt,
    write_atomic,
)
from satfault_drake.sweep.config import Sweep, SweepError, _err, load_sweep, sweep_yaml
from satfault_drake.sweep.executors import dask_client, default_workers, run_dask, run_local, tasks
from satfault_drake.sweep.montecarlo import (
    BOUNDARY_FILE,
    CLASSES_CSV,
    CLASSES_JSON,
    add_classes,
    class_summary,
    plot_boundary,
    summary_csv,
    summary_json,
)
from satfault_drake.sweep.store import (
    HEATMAP_FILE,
    RESULTS_FILE,
    SWEEP_FILE,
    Table,
    _cell,
    _key,
    _order,
    _parse_cell,
    finished_rows,
    header_of,
    locked_folder,
    rewrite_in_order,
)


@dc.dataclass
class SweepResult:
    """What a sweep produced: its rows (every finished run), the folder, and what ran now."""

    out_dir: Path
    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    wall_s: float
    heatmap: Path | None
    # A sweep with `classify`: the fraction of each class per scenario
    # (montecarlo.class_summary), and the boundary figure; None otherwise.
    classes: list[dict[str, Any]] | None = None
    boundary: Path | None = None


def _progress_bar(total: int, skipped: int) -> ProgressBar:
    """Runs done against the sweep's runs, with the time left at the rate of this session."""

    def describe(done: float, elapsed: float) -> str:
        ran, left = done - skipped, total - done
        eta = f", ~{elapsed / ran * left:.0f} s left" if ran and left else ""
        return f"{done:.0f}/{total} runs ({elapsed:.0f} s{eta})  "

    bar = ProgressBar(total, describe)
    bar.update(skipped, force=True)
    return bar


def _stderr_note(text: str) -> None:
    print(f"satfault: {text}", file=sys.stderr)


def run_sweep(
    sweep: str | Path | Sweep,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: Any = None,
    force: bool = False,
    progress: bool = False,
    heatmap: bool = True,
    note: Callable[[str], None] = _stderr_note,
) -> SweepResult:
    """Runs a sweep (a file or a loaded :class:`Sweep`) into ``out_dir``; returns its rows.

    Points already in ``out_dir``/results.csv from the same sweep are kept, not rerun. A folder
    holding another sweep is refused unless ``force`` (its results.csv is then kept under
    another name), and so is a folder another sweep is running into. ``workers`` processes
    (default: every core) run the points; ``scheduler`` (a Dask scheduler address or a
    ``distributed.Client``) sends them to a Dask cluster instead. Rows come in point order
    (by point, then the scenarios in the sweep's order), as results.csv holds them at the end.

    Args:
        sweep: A sweep file, a bundled sweep's name, or a loaded :class:`Sweep`.
        out_dir: The sweep's folder (results.csv, sweep.yaml, heatmap.png).
        workers: Local worker processes; None for one per core.
        scheduler: A Dask scheduler's address or a ``distributed.Client``, in place of
            local workers.
        force: Whether to start this sweep in a folder of another one.
        progress: Whether to draw a progress bar on stderr.
        heatmap: Whether to draw heatmap.png at the end.
        note: Where one-line notes go (stderr by default).

    Returns:
        The rows, with how many ran now, how many were already done, and the wall time.

    Raises:
        SweepError: Bad input (the sweep, the folder, the workers or the scheduler), in one
            line.
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    if scheduler is not None and workers is not None:
        raise SweepError("--workers: not with --scheduler (the cluster has its own workers)")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise _err("--workers", workers, "expected an integer >= 1")
    given = Path(out_dir)
    out = resolve_output(given, "--out", inner=INNER_NAME_BYTES)  # before anything is checked
    if ".." not in given.parts and Path(os.path.abspath(given)) == out:
        out = given  # the same folder, named in the messages as the user gave it
    all_tasks = tasks(sweep)
    known = {_key(t["row"], sweep) for t in all_tasks}
    results = out / RESULTS_FILE
    client, own_client = dask_client(scheduler) if scheduler is not None else (None, False)
    start = time.perf_counter()
    try:
        with locked_folder(sweep, out, force, note):
            rows = finished_rows(sweep, results, known)
            if header_of(results) not in (None, sweep.columns):  # classify added or removed
                add_classes(sweep, rows)
                rewrite_in_order(sweep, results, rows)
            write_atomic(out / SWEEP_FILE, sweep_yaml(sweep))
            done = {_key(r, sweep) for r in rows}
            pending = [t for t in all_tasks if _key(t["row"], sweep) not in done]
            ran = _run_pending(sweep, pending, rows, results, workers, client, progress, note)
            rows.sort(key=_order(sweep))
            add_classes(sweep, rows)  # (the thresholds may have changed since a row was run)
            rewrite_in_order(sweep, results, rows)
            figure = boundary = summary = None
            if sweep.config.classify is not None:
                summary = class_summary(sweep, rows)
                write_atomic(out / CLASSES_JSON, summary_json(sweep, summary))
                write_atomic(out / CLASSES_CSV, summary_csv(summary))
            if heatmap:
                from satfault_drake.plotting import save_figure
                from satfault_drake.sweep.heatmap import plot_heatmap

                figure = save_figure(plot_heatmap(sweep, rows), out / HEATMAP_FILE)
                if summary is not None and sum(not a.is_text for a in sweep.axes) >= 2:
                    boundary = save_figure(plot_boundary(sweep, rows), out / BOUNDARY_FILE)
    finally:
        if own_client and client is not None:
            client.close()
    return SweepResult(
        out_dir=out,
        rows=rows,
        ran=ran,
        skipped=sweep.num_runs - ran,
        wall_s=time.perf_counter() - start,
        heatmap=figure,
        classes=summary,
        boundary=boundary,
    )


def _run_pending(
    sweep: Sweep,
    pending: list[dict[str, Any]],
    rows: list[dict[str, Any]],
    results: Path,
    workers: int | None,
    client: Any,
    progress: bool,
    note: Callable[[str], None],
) -> int:
    """Runs the pending tasks, appending each row to the table and ``rows``; returns how many."""
    table = Table(results, sweep.columns)
    bar = _progress_bar(sweep.num_runs, len(rows)) if progress else None
    ran = 0
    try:
        with signals_as_interrupt():
            if not pending:
                stream: Iterable[dict[str, Any]] = ()
            elif client is not None:
                stream = run_dask(pending, client, sweep.digest)
            else:
                stream = run_local(pending, min(workers or default_workers(), len(pending)))
            try:
                for row in stream:
                    if row["status"] == "interrupted":
                        continue  # not a result: the point runs again when resumed
                    add_classes(sweep, [row])
                    table.append(row)
                    # As read back from results.csv: every column, numbers parsed.
                    rows.append({c: _parse_cell(c, _cell(row.get(c))) for c in sweep.columns})
                    ran += 1
                    if bar is not None:
                        bar.update(len(rows), force=True)
            except (KeyboardInterrupt, BrokenProcessPool) as e:
                if bar is not None:
                    bar.close()
                    bar = None
                why = "interrupted" if isinstance(e, KeyboardInterrupt) else "a worker died"
                note(
                    f"sweep {why}: {len(rows)} of {sweep.num_runs} runs are in {results}; "
                    "rerun the same command to continue"
                )
                if isinstance(e, BrokenProcessPool):
                    raise KeyboardInterrupt from e
                raise
    finally:
        table.close()
        if bar is not None:
            bar.close()
    return ran


def summary_line(result: SweepResult) -> str:
    """One line: how many runs ended how, and where the table is.

    Args:
        result: A finished sweep.

    Returns:
        The line.

    Raises:
        Nothing.
    """
    counts: dict[str, int] = {}
    for row in result.rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    statuses = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
    return (
        f"{len(result.rows)} runs ({statuses}); {result.ran} run now in {result.wall_s:.1f} s, "
        f"{result.skipped} already done -> {result.out_dir / RESULTS_FILE}"
    )
