"""Where a sweep's runs go: local worker processes or a Dask cluster, one function per point.

:func:`run_point` runs one point from a self-contained task (the resolved scenario as YAML
text and the point's overrides), so it runs unchanged in a local worker or on a Dask worker.
Local workers are replaced after :data:`TASKS_PER_WORKER` runs: pydrake 1.51 never frees a
diagram holding Python LeafSystems (see :mod:`satfault_drake.bench`), so recycling bounds the
memory of a sweep of any size. Local workers die with the sweep: each asks the kernel for
SIGKILL when its parent dies (Linux ``PR_SET_PDEATHSIG``) and also watches its parent's pid,
so a ``kill -9`` of the sweep leaves no worker (nor multiprocessing's resource tracker, which
exits when the last of them has gone).
"""

from __future__ import annotations

import contextlib
import ctypes
import itertools
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from satfault_drake.files import one_line
from satfault_drake.scenario import ScenarioError, dump_scenario, load_scenario
from satfault_drake.sweep.config import Sweep, SweepError, flatten_metrics, point_overrides

# A worker process is replaced after this many runs: each run's diagram stays in memory
# (~1.9 MB, satfault_drake/bench.py), so a worker never holds more than ~40 MB of them.
TASKS_PER_WORKER = 20
# How often a worker checks that its parent is alive [s] (where PR_SET_PDEATHSIG is missing).
PARENT_POLL_S = 0.5
# How long a sweep waits for a dask scheduler to answer before it stops with "cannot connect".
SCHEDULER_TIMEOUT_S = 10.0


def run_point(task: dict[str, Any]) -> dict[str, Any]:
    """Runs one point of a sweep and returns its row; the function the workers run.

    ``task`` holds the row's identifying columns (``row``), the resolved scenario as YAML text
    (``scenario_yaml``) and the point's ``overrides``. A point whose scenario does not validate
    is a row with status ``rejected``; an error while building or running it is ``failed``.
    Self-contained (no files read but the scenario's URDF), so it runs on any Dask worker.
    """
    from satfault_drake.simulate import run_simulation

    row = dict(task["row"])
    try:
        scenario = load_scenario(data=task["scenario_yaml"], overrides=task["overrides"])
    except ScenarioError as e:
        row.update(status="rejected", reason=one_line(e))
        return row
    try:
        result = run_simulation(scenario)
    except Exception as e:  # a block that refuses its inputs, a URDF that does not parse...
        row.update(status="failed", reason=one_line(f"{type(e).__name__}: {e}"))
        return row
    s = result.summary
    row.update(
        status=s["status"],
        reason=one_line(s["reason"]),
        t_end=s["t_end"],
        wall_s=s["wall_s"],
        build_s=s["build_s"],
        warnings=one_line("; ".join(s["warnings"])),
    )
    row.update(flatten_metrics(s["metrics"]))
    return row


def tasks(sweep: Sweep) -> list[dict[str, Any]]:
    """Every run of the sweep in point order (point by point, the scenarios interleaved)."""
    yamls = [dump_scenario(s) for s in sweep.scenarios]
    out = []
    for k, values in enumerate(sweep.points):
        overrides = point_overrides(sweep, values)
        for scenario, text in zip(sweep.scenarios, yamls, strict=True):
            law = overrides.get("controller.law", scenario.controller.law)
            row = {"point": k, "scenario": scenario.name, "law": law}
            row.update({a.column: v for a, v in zip(sweep.axes, values, strict=True)})
            out.append({"row": row, "scenario_yaml": text, "overrides": overrides})
    return out


# --------------------------------------------------------------------------------------------
# Local worker processes.


def _die_with_parent(parent: int) -> None:
    """Makes this process end when ``parent`` does: PR_SET_PDEATHSIG, and a watching thread."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            pr_set_pdeathsig = 1
            libc.prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    if os.getppid() != parent:  # the parent died before the signal was asked for
        os._exit(1)
    threading.Thread(target=watch, name="satfault-parent-watch", daemon=True).start()


def _init_worker(parent: int) -> None:
    # Ctrl-C reaches the whole process group: the parent stops the sweep and the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)


def default_workers() -> int:
    """The cores this process may use."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def run_local(pending: list[dict[str, Any]], workers: int) -> Iterator[dict[str, Any]]:
    """Runs the tasks in worker processes; yields rows as they finish."""
    # `spawn`: max_tasks_per_child needs a start method other than fork, and a fresh interpreter
    # keeps the workers independent of what the parent (a notebook, a test) has loaded.
    executor = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        max_tasks_per_child=TASKS_PER_WORKER,
        initializer=_init_worker,
        initargs=(os.getpid(),),
    )
    clean = False
    try:
        # At most two tasks queued per worker, so an interrupted sweep has little to cancel.
        queue = iter(pending)
        running: set[Future[dict[str, Any]]] = set()
        for task in itertools.islice(queue, 2 * workers):
            running.add(executor.submit(run_point, task))
        while running:
            done, running = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                yield future.result()
                for task in itertools.islice(queue, 1):
                    running.add(executor.submit(run_point, task))
        clean = True
    finally:
        if clean:
            executor.shutdown(wait=True)
        else:  # interrupted, or a worker died: stop the runs in progress too
            processes = list(getattr(executor, "_processes", {}).values())
            executor.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                with contextlib.suppress(Exception):
                    process.terminate()


# --------------------------------------------------------------------------------------------
# Dask.


def dask_client(scheduler: Any) -> tuple[Any, bool]:
    """A dask.distributed Client for an address (made here, closed after) or a given Client."""
    try:
        from distributed import Client
    except ImportError:
        raise SweepError(
            "--scheduler: dask.distributed is not installed (pip install 'dask[distributed]')"
        ) from None
    if isinstance(scheduler, Client):
        return scheduler, False
    try:
        client = Client(str(scheduler), timeout=f"{SCHEDULER_TIMEOUT_S:g}s")  # type: ignore[no-untyped-call]
        return client, True
    except (OSError, TimeoutError) as e:
        raise SweepError(
            f"--scheduler {one_line(scheduler, 200)}: cannot connect ({one_line(e, 200)})"
        ) from None


def run_dask(pending: list[dict[str, Any]], client: Any, digest: str) -> Iterator[dict[str, Any]]:
    """Runs the tasks on a Dask cluster; yields rows as they finish."""
    from distributed import as_completed

    futures = [
        client.submit(
            run_point,
            task,
            key=f"satfault-sweep-{digest[:12]}-{task['row']['scenario']}-{task['row']['point']}",
            pure=False,
        )
        for task in pending
    ]
    finished = False
    try:
        for future in as_completed(futures):  # type: ignore[no-untyped-call]
            yield future.result()
        finished = True
    finally:
        if not finished:
            client.cancel(futures)
