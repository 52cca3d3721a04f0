"""Every example a ``satfault ... --help`` prints runs, as a user would type it.

The examples of one help run in order in a fresh folder: a later example reads what an earlier
one wrote (``plot runs/fig3`` after ``run ... --out runs/fig3``). Each exits 0, or the status
its text states (``(exit status N ...)``), and the files it names exist afterwards: every
``--out`` and ``--save-runs``, and a ``(writes FILE)`` noted beside it. A line ending in ``&``
starts a process that the next line pairs with (the two processes of ``satfault device`` and
``satfault control``); both are real processes, waited for with a time limit and stopped by
their PID. Every other example runs in this process (``cli.main``), without a new Drake import.

What an example names as the user's own (``my_sweep.yaml``, ``my_arm.urdf``, a ROS
description package, the checkout's ``diagrams/`` and ``tests/golden/``) is made by
``_given`` below; the Dask scheduler of the sweep's last example is a local one on loopback,
started here, whose address replaces the example's; and the two processes of a pair get
channel names of this test's own (``--set device.status_channel=...``), so that no other run
on the bus mixes in, and the status timeout tests/test_device.py gives its real-time runs (a
loaded machine can stall a process past the default 20 periods). The pairs run in real time at
1 kHz: they take turns with tests/test_device.py (its xdist group).
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT
from test_description_packages import make_arm

from satfault_drake import cli

EXAMPLE_SCHEDULER = "tcp://127.0.0.1:8786"
PROCESS_LIMIT_S = 180


def _helps() -> dict[str, str]:
    """Each help's name -> its epilog (device and control share one: it runs once)."""
    parser = cli.make_parser()
    epilogs = {"satfault": parser.epilog or ""}
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, subparser in sub.choices.items():
        if subparser.epilog not in epilogs.values():
            epilogs[name] = subparser.epilog or ""
    return epilogs


def _examples(epilog: str) -> list[tuple[str, str]]:
    """The epilog's examples as (command line, its note in parentheses or "")."""
    head, _, body = epilog.partition("\n")
    assert head == "examples:", head
    lines = body.replace("\\\n", " ").splitlines()
    examples = []
    for line in lines:
        command, note = re.fullmatch(r"\s*(.*?)(?:\s{2,}\((.*)\))?\s*", line).groups()
        examples.append((command, note or ""))
    return examples


HELPS = _helps()


def test_every_help_has_examples_and_every_subcommand_is_covered():
    parser = cli.make_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) - set(HELPS) == {"control"}  # (device's epilog is control's)
    assert sub.choices["control"].epilog == sub.choices["device"].epilog
    for name, epilog in HELPS.items():
        examples = _examples(epilog)
        assert examples and all(c.startswith("satfault ") for c, _ in examples), name


def _given(folder: Path) -> None:
    """The files the examples name as the user's (or the checkout's) own."""
    (folder / "my_sweep.yaml").write_text(
        "name: my_sweep\n"
        "description: the ideal run over two faults, short runs\n"
        "scenarios: [ideal]\n"
        "set: [duration=0.5]\n"
        "axes:\n"
        "  - field: actuator.delta\n"
        "    values: [0.0, 0.2]\n"
        "mode: grid\n"
        "metric: mean_e_tail\n"
    )
    shutil.copy(ROOT / "satfault_drake" / "models" / "ur5e.urdf", folder / "my_arm.urdf")
    gripper = make_arm(folder, package="my_robot_description", fingers=True)
    gripper.rename(gripper.with_name("my_gripper.urdf"))
    (folder / "diagrams").mkdir()
    shutil.copy(ROOT / "diagrams" / "ideal.yaml", folder / "diagrams")
    (folder / "tests" / "golden").mkdir(parents=True)
    for name in ("ideal", "fig3_proposed_sat_fault"):
        shutil.copy(ROOT / "tests" / "golden" / f"{name}.npz", folder / "tests" / "golden")


def _expected_status(note: str) -> int:
    found = re.search(r"exit status (\d)", note)
    return int(found.group(1)) if found else 0


def _stated_outputs(argv: list[str], note: str) -> list[str]:
    outputs = [argv[k + 1] for k, a in enumerate(argv[:-1]) if a in ("--out", "--save-runs")]
    written = re.search(r"writes (\S+)", note)
    return outputs + ([written.group(1)] if written else [])


def _run_pair(first: list[str], second: list[str], folder: Path) -> list[int]:
    """Two processes, the first started in the background as the example's ``&`` does."""
    base = [sys.executable, "-m", "satfault_drake.cli"]
    tag = f"{os.getpid()}_{len(list(folder.glob('runs/*')))}"
    own = [
        *("--set", f"device.status_channel=ST_{tag}", "--set", f"device.command_channel=CMD_{tag}"),
        *("--set", "device.status_timeout_periods=1000"),
    ]
    procs = [
        subprocess.Popen(
            [*base, *argv, *own], cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        for argv in (first, second)
    ]
    codes = []
    try:
        for proc in procs:
            out, err = proc.communicate(timeout=PROCESS_LIMIT_S)
            assert proc.returncode == 0, (proc.args, err.decode())
            codes.append(proc.returncode)
    finally:
        for proc in procs:
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
    return codes


def _params() -> list:
    """One per help; the ones with a pair of processes in the real-time runs' xdist group."""
    return [
        pytest.param(name, marks=pytest.mark.xdist_group("device"))
        if any(c.endswith("&") for c, _ in _examples(epilog))
        else name
        for name, epilog in HELPS.items()
    ]


@pytest.mark.parametrize("help_name", _params())
def test_the_examples_of_a_help_run(help_name, tmp_path, monkeypatch, capsys):
    folder = tmp_path / "work"
    folder.mkdir()
    _given(folder)
    monkeypatch.chdir(folder)
    examples = _examples(HELPS[help_name])
    cluster = None
    if any(EXAMPLE_SCHEDULER in c for c, _ in examples):
        import distributed

        cluster = distributed.LocalCluster(
            host="127.0.0.1", protocol="tcp", n_workers=1, threads_per_worker=1,
            processes=False, dashboard_address=None,
        )  # fmt: skip
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    try:
        k = 0
        while k < len(examples):
            command, note = examples[k]
            if cluster is not None:
                command = command.replace(EXAMPLE_SCHEDULER, cluster.scheduler_address)
            argv = shlex.split(command)[1:]
            if argv[-1] == "&":  # this process and the next example's, paired
                partner, partner_note = examples[k + 1]
                second = shlex.split(partner)[1:]
                _run_pair(argv[:-1], second, folder)
                for path in _stated_outputs(argv, note) + _stated_outputs(second, partner_note):
                    assert (folder / path).exists(), (command, path)
                k += 2
                continue
            code = cli.main(argv)
            captured = capsys.readouterr()
            assert code == _expected_status(note), (command, captured.err)
            for path in _stated_outputs(argv, note):
                assert (folder / path).exists(), (command, path)
            if "--quiet" in argv and argv[0] == "run":  # it prints only the run folder
                assert (Path(captured.out.strip()) / "summary.json").is_file(), command
            k += 1
    finally:
        if cluster is not None:
            cluster.close()
