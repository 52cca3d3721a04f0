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
import socket
import struct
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

    Args:
        task: The point: ``row``, ``scenario_yaml`` and ``overrides``.

    Returns:
        The row: the identifying columns, the status, t_end, wall time and the run's metrics.

    Raises:
        Nothing for a bad point or a failing run: those are rows (``rejected``, ``failed``).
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
    """The cores this process may use.

    Returns:
        The number of cores in this process's affinity mask (else the machine's count).

    Raises:
        Nothing: it falls back to 1 when the count is unknown.
    """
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


# The schemes of a scheduler's address: Dask's network comms (a bare HOST:PORT is tcp), and
# inproc, a cluster in this process (distributed.LocalCluster(processes=False)).
SCHEDULER_SCHEMES = ("tcp", "tls", "inproc")
# Dask's default scheduler port, for an address without one.
SCHEDULER_PORT = 8786
# A scheduler's first message (its handshake: a few settings) is at most this long [bytes].
MAX_HANDSHAKE_BYTES = 1 << 20


def _scheduler_error(address: str, what: str) -> SweepError:
    return SweepError(f"--scheduler {one_line(address, 200)}: {what}")


def scheduler_location(address: str) -> tuple[str, str, int]:
    """(scheme, host, port) of a scheduler's address: ``tcp://HOST:PORT``, ``tls://HOST:PORT``
    or ``HOST:PORT`` (tcp); the port defaults to 8786.

    Raises:
        SweepError: another scheme, or no host, or a port not in 1-65535 (one line).
    """
    scheme, sep, location = address.strip().partition("://")
    if not sep:
        scheme, location = "tcp", address.strip()
    allowed = "allowed: tcp://HOST:PORT, tls://HOST:PORT or HOST:PORT (a Dask scheduler)"
    if scheme not in SCHEDULER_SCHEMES:
        allowed += ", or inproc://... (a cluster in this process)"
        raise _scheduler_error(address, f"the scheme {scheme!r} is not allowed; {allowed}")
    if scheme == "inproc":  # (an address of this process's own: no host, no port)
        return scheme, location, 0
    host, colon, port_text = location.rpartition(":")
    if not colon or "]" in port_text:  # no port (an IPv6 address in brackets has colons)
        host, port_text = location, str(SCHEDULER_PORT)
    host = host.removeprefix("[").removesuffix("]")
    if not host or "/" in host or not port_text.isdigit():
        raise _scheduler_error(address, f"no HOST:PORT in it; {allowed}")
    port = int(port_text)
    if not 1 <= port <= 65535:
        raise _scheduler_error(address, f"the port {port} is not allowed; one in 1-65535")
    return scheme, host, port


def _receive(sock: socket.socket, size: int, deadline: float, address: str) -> bytes:
    """Exactly ``size`` bytes from ``sock`` by ``deadline`` (time.monotonic())."""
    chunks, left = [], size
    while left > 0:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise _scheduler_error(
                address, f"no answer within {SCHEDULER_TIMEOUT_S:g} s (is it a Dask scheduler?)"
            )
        sock.settimeout(remaining)
        try:
            chunk = sock.recv(min(left, 65536))
        except TimeoutError:
            continue
        if not chunk:
            raise _scheduler_error(
                address, "it closed the connection before its handshake (not a Dask scheduler)"
            )
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def probe_scheduler(address: str, deadline: float) -> None:
    """Checks that a Dask scheduler answers at ``address`` by ``deadline`` (time.monotonic()):
    connects, and reads its handshake (the first message a scheduler sends) with a bounded
    read, so that a peer that says nothing, or anything but Dask's protocol, is refused
    before distributed trusts its length fields.

    Raises:
        SweepError: the scheme, the address, no connection, no answer by the deadline, or a
            first message that is not a Dask handshake (one line).
    """
    from distributed.protocol.core import loads
    from distributed.protocol.utils import unpack_frames

    scheme, host, port = scheduler_location(address)
    if scheme == "inproc":  # no peer to probe: the scheduler is in this process
        return
    try:
        left = max(deadline - time.monotonic(), 0.01)
        sock = socket.create_connection((host, port), timeout=left)
    except OSError as e:
        raise _scheduler_error(address, f"cannot connect ({one_line(e, 200)})") from None
    not_dask = "its first message is not a Dask handshake (not a Dask scheduler)"
    try:
        if scheme == "tls":
            sock = _tls_socket(sock, host, deadline, address)
        (size,) = struct.unpack("Q", _receive(sock, 8, deadline, address))
        if not 16 <= size <= MAX_HANDSHAKE_BYTES:
            raise _scheduler_error(address, f"{not_dask}: it announces {size} bytes")
        message = _receive(sock, size, deadline, address)
        (count,) = struct.unpack_from("Q", message)
        if not 1 <= count <= size // 8 - 1:
            raise _scheduler_error(address, not_dask)
        frames, missing = unpack_frames(message, partial=True)
        handshake = loads(frames, deserialize=False) if not missing else None  # type: ignore[no-untyped-call]
        if isinstance(handshake, dict):  # ours back, so the scheduler sees a complete one
            sock.sendall(_handshake(handshake))
    except SweepError:
        raise
    except OSError as e:
        raise _scheduler_error(address, f"cannot connect ({one_line(e, 200)})") from None
    except Exception:  # (msgpack's and struct's errors on garbage)
        handshake = None
    finally:
        sock.close()
    if not (isinstance(handshake, dict) and {"compression", "python"} <= handshake.keys()):
        raise _scheduler_error(address, not_dask)


def _handshake(theirs: dict[str, Any]) -> bytes:
    """Dask's handshake message as its tcp comm frames it: the length, the frames' prelude,
    the frames (this process's Python and the scheduler's pickle protocol, no compression)."""
    from distributed.protocol.core import dumps
    from distributed.protocol.utils import pack_frames_prelude

    info = {
        "compression": None,
        "python": tuple(sys.version_info)[:3],
        "pickle-protocol": theirs.get("pickle-protocol", 5),
    }
    frames = [bytes(frame) for frame in dumps(info)]
    body = pack_frames_prelude(frames) + b"".join(frames)
    return struct.pack("Q", len(body)) + body


def _tls_socket(sock: socket.socket, host: str, deadline: float, address: str) -> Any:
    """The socket with TLS on it, with the client settings of Dask's configuration."""
    import ssl

    from distributed.security import Security

    security = Security()  # type: ignore[no-untyped-call]
    context = security.get_connection_args("client").get("ssl_context")  # type: ignore[no-untyped-call]
    if context is None:
        sock.close()
        raise _scheduler_error(
            address,
            "tls:// needs Dask's TLS settings (distributed.comm.tls.ca-file, .client.cert and "
            ".client.key in the Dask configuration)",
        )
    sock.settimeout(max(deadline - time.monotonic(), 0.01))
    try:
        return context.wrap_socket(sock, server_hostname=host if context.check_hostname else None)
    except (OSError, ssl.SSLError) as e:
        sock.close()
        raise _scheduler_error(address, f"the TLS handshake failed ({one_line(e, 200)})") from None


def dask_client(scheduler: Any) -> tuple[Any, bool]:
    """A dask.distributed Client for an address (made here, closed after) or a given Client.

    Connecting takes at most :data:`SCHEDULER_TIMEOUT_S` in all: the probe of the address
    (:func:`probe_scheduler`), then distributed's own connection, its handshake and the
    scheduler's first replies, bounded together by what is left.

    Raises:
        SweepError: dask.distributed is missing, or the address is refused or does not
            answer in time (one line).
    """
    try:
        from distributed import Client
    except ImportError:
        raise SweepError(
            "--scheduler: dask.distributed is not installed (pip install 'dask[distributed]')"
        ) from None
    if isinstance(scheduler, Client):
        return scheduler, False
    address = str(scheduler)
    deadline = time.monotonic() + SCHEDULER_TIMEOUT_S
    probe_scheduler(address, deadline)

    class BoundedClient(Client):
        """A Client whose start (connection, handshake, first replies) ends by the deadline."""

        def start(self, **kwargs: Any) -> None:
            left = max(deadline - time.monotonic(), 0.1)
            super().start(callback_timeout=left, **kwargs)  # type: ignore[no-untyped-call]  # (a keyword of distributed's sync)

    try:
        left = max(deadline - time.monotonic(), 0.1)
        client = BoundedClient(address, timeout=f"{left:.3f}s")  # type: ignore[no-untyped-call]
        return client, True
    except TimeoutError:  # (before OSError: TimeoutError is one)
        raise _scheduler_error(
            address,
            f"no answer within {SCHEDULER_TIMEOUT_S:g} s (it answered the handshake, then not "
            "as a Dask scheduler)",
        ) from None
    except (OSError, ValueError) as e:  # (ValueError: an inproc address of another process)
        raise _scheduler_error(address, f"cannot connect ({one_line(e, 200)})") from None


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
