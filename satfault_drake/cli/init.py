"""``satfault init``: a scenario for the user's own arm, written from its URDF."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from satfault_drake.cli.common import EXIT_OK, CliError, subparser


def _numbers(option: str, text: str) -> list[float]:
    try:
        values = [float(x) for x in text.replace(",", " ").split()]
    except ValueError:
        raise CliError(f"{option}: {text!r} is not allowed; numbers separated by commas") from None
    if not values or not all(math.isfinite(x) for x in values):
        raise CliError(f"{option}: {text!r} is not allowed; finite numbers separated by commas")
    return values


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Adds ``satfault init`` (its options, its handler) to the subcommands ``sub``."""
    init = subparser(
        sub,
        "init",
        "write a scenario for your own arm from its URDF (every size, gain and limit derived)",
        "Writes a commented scenario that runs as written: the sizes n, p, w from the URDF, "
        "theta_hat a stated fraction of the URDF's Θ, q0 the middle of the joints' ranges (or "
        "--q0), a desired path through X(q0) checked to be reachable and away from singular "
        "configurations and joint limits, u_max the URDF's effort limits, and the gains "
        "scaled to the arm's inertia by the rule each comment states "
        "(satfault_drake/init.py). Nothing is written when a check fails (exit status 2).",
        "examples:\n"
        "  satfault init --urdf my_arm.urdf --ee tool0 --out my_arm.yaml\n"
        "  satfault run my_arm.yaml --set duration=1\n"
        "  satfault init --urdf package://my_robot_description/urdf/my_gripper.urdf --ee tool \\\n"
        "      --package-path share/my_robot_description \\\n"
        "      --lock finger_joint1=0.02 --lock finger_joint2=0.02 --out my_gripper.yaml",
    )
    init.add_argument("--urdf", required=True, metavar="FILE_OR_PACKAGE_URI", help="the URDF")
    init.add_argument("--ee", required=True, metavar="FRAME", help="the end-effector frame")
    init.add_argument("--out", required=True, metavar="SCENARIO.yaml", help="the scenario file")
    init.add_argument("--force", action="store_true", help="replace an existing --out file")
    init.add_argument("--law", default="proposed", help="ideal, aux or proposed (default proposed)")
    init.add_argument("--base-link", default="", help="the free root link to weld to the world")
    init.add_argument(
        "--lock",
        action="append",
        default=[],
        metavar="JOINT=VALUE",
        help="weld a joint at a position [rad or m] (fingers, a mimic pair); repeatable",
    )
    init.add_argument(
        "--task-axes", metavar="AXES", help="world axes of the task, e.g. 0,1,2 or xz"
    )
    init.add_argument("--q0", metavar="Q1,Q2,...", help="the start pose [rad or m]")
    init.add_argument(
        "--package-path",
        action="append",
        default=[],
        metavar="FOLDER",
        help="a ROS package folder the URDF's package:// URIs use; repeatable",
    )
    init.add_argument(
        "--theta-fraction",
        type=float,
        default=0.8,
        metavar="F",
        help="theta_hat(0) as this fraction of the URDF's Θ (default 0.8)",
    )
    init.set_defaults(func=cmd_init)


def cmd_init(args: argparse.Namespace) -> int:
    from satfault_drake.init import InitRequest, init_scenario

    locks: dict[str, float] = {}
    for item in args.lock:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise CliError(f"--lock: {item!r} is not allowed; JOINT=VALUE")
        locks[name.strip()] = _numbers("--lock", value)[0]
    axes = None
    if args.task_axes is not None:
        text = args.task_axes.strip().lower()
        if text and set(text) <= set("xyz"):
            axes = ["xyz".index(c) for c in text]
        else:
            axes = [int(x) for x in _numbers("--task-axes", text)]
    request = InitRequest(
        urdf=args.urdf,
        end_effector_frame=args.ee,
        law=args.law,
        base_link=args.base_link,
        lock_joints=locks,
        task_axes=axes,
        q0=_numbers("--q0", args.q0) if args.q0 is not None else None,
        package_paths=[str(Path(p).resolve()) for p in args.package_path],
        theta_fraction=args.theta_fraction,
    )
    path, scenario, plan = init_scenario(request, Path(args.out), force=args.force)
    n, p = len(scenario.initial.q), len(scenario.robot.task_axes)
    print(
        f"{path}: {scenario.name}, n = {n} joints, p = {p} task axes, w = "
        f"{len(scenario.initial.theta_hat)} parameters; path amplitude {plan.amplitude} m, "
        f"cond J <= {plan.worst_condition:.3g} along it. Run it: satfault run {path}"
    )
    return EXIT_OK
