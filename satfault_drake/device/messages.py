"""The messages of the two-process run: Drake's ``lcmt_panda_status`` and ``lcmt_panda_command``
for an n-joint arm, and what each side accepts of them.

The contract a device bridge speaks (README, "The device over LCM"):

status (device -> controller, one per servo period T, channel ``device.status_channel``)
    ``utime``             the device's time t_k = k T [µs] (int64), k = 0, 1, ...
    ``num_joints``        n
    ``joint_position``    q̃(t_k) [rad], the encoders' (the true q without ``sensing``)
    ``joint_velocity``    v̂(t_k) [rad/s], the device's velocity estimate
    ``joint_torque``      τ_applied over [t_{k−1}, t_k) [N·m] (after saturation and fault)
    ``joint_torque_desired``  the command τᵖ held over [t_{k−1}, t_k) [N·m]
    ``robot_utime``       the device's wall clock when it sent the status [µs since the epoch]
    ``control_command_success_rate``  fraction of the last 100 periods with a fresh command
    ``robot_mode``        1 idle (no command yet), 2 applying commands, 4 stopped (zero torque:
                          the last command is stale)
    ``control_mode``      CONTROL_MODE_TORQUE
    the other arrays (desired position, velocity, acceleration, external torque): n zeros.

command (controller -> device, one per status, channel ``device.command_channel``)
    ``utime``             the ``utime`` of the status it was computed from [µs]
    ``num_joint_torque``  n; ``joint_torque`` τᵖ [N·m]
    ``num_joint_position`` = ``num_joint_velocity`` = 0
    ``control_mode_expected``  CONTROL_MODE_TORQUE
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status

TORQUE_MODE = lcmt_panda_status.CONTROL_MODE_TORQUE
# robot_mode values (libfranka's RobotMode numbering).
MODE_IDLE, MODE_MOVE, MODE_STOPPED = 1, 2, 4
# Why a message was refused (the keys of the counts in the summaries).
REFUSALS = ("malformed", "wrong_joint_count", "non_finite", "wrong_mode")


def utime_of(t: float) -> int:
    """A time [s] as an LCM utime [µs], rounded to the microsecond."""
    return int(round(t * 1e6))


def status_message(
    k_utime: int,
    measured: np.ndarray,
    tau_applied: np.ndarray,
    tau_cmd: np.ndarray,
    success_rate: float,
    mode: int,
    wall_time: float,
) -> bytes:
    """The encoded status of the contract (see the module docstring).

    Args:
        k_utime: The device's time t_k [µs].
        measured: (q̃, v̂), 2n entries [rad, rad/s].
        tau_applied: The torque applied over the last period [N·m].
        tau_cmd: The command held over the last period [N·m].
        success_rate: Fraction of recent periods with a fresh command.
        mode: MODE_IDLE, MODE_MOVE or MODE_STOPPED.
        wall_time: The device's wall clock [s since the epoch].

    Returns:
        The message's bytes.
    """
    n = tau_applied.size
    msg = lcmt_panda_status()
    msg.utime = k_utime
    msg.num_joints = n
    msg.joint_position = measured[:n].tolist()
    msg.joint_velocity = measured[n:].tolist()
    msg.joint_torque = tau_applied.tolist()
    msg.joint_torque_desired = tau_cmd.tolist()
    zeros = [0.0] * n
    msg.joint_position_desired = zeros
    msg.joint_velocity_desired = zeros
    msg.joint_acceleration_desired = zeros
    msg.joint_torque_external = zeros
    msg.control_command_success_rate = float(success_rate)
    msg.robot_mode = mode
    msg.robot_utime = int(wall_time * 1e6)
    msg.control_mode = TORQUE_MODE
    return bytes(msg.encode())


def command_message(utime: int, tau: np.ndarray) -> bytes:
    """The encoded command: ``tau`` [N·m] computed from the status of ``utime`` [µs].

    Args:
        utime: The utime of the status the command answers.
        tau: The joint torques τᵖ [N·m].

    Returns:
        The message's bytes.
    """
    msg = lcmt_panda_command()
    msg.utime = utime
    msg.num_joint_position = 0
    msg.joint_position = []
    msg.num_joint_velocity = 0
    msg.joint_velocity = []
    msg.num_joint_torque = int(tau.size)
    msg.joint_torque = [float(x) for x in tau]
    msg.control_mode_expected = TORQUE_MODE
    return bytes(msg.encode())


@dc.dataclass(frozen=True)
class Status:
    """A status as the controller accepts it."""

    utime: int
    state: np.ndarray  # (q̃, v̂)
    tau_applied: np.ndarray
    robot_utime: int
    mode: int


@dc.dataclass(frozen=True)
class Command:
    """A command as the device accepts it (``tau`` None: refused, see ``refusal``)."""

    utime: int
    tau: np.ndarray | None
    refusal: str = ""


def read_status(data: bytes, n: int) -> Status | str:
    """The status in ``data``, or why it is refused (one of :data:`REFUSALS`).

    Args:
        data: The message's bytes.
        n: The arm's joint count.

    Returns:
        The accepted status, or the refusal's key.
    """
    try:
        msg = lcmt_panda_status.decode(data)
    except Exception:  # the message's own decoder: a wrong fingerprint or a short buffer
        return "malformed"
    if msg.num_joints != n:
        return "wrong_joint_count"
    state = np.array([*msg.joint_position, *msg.joint_velocity], dtype=float)
    tau = np.array(msg.joint_torque, dtype=float)
    if tau.size != n or not (np.isfinite(state).all() and np.isfinite(tau).all()):
        return "non_finite" if tau.size == n else "wrong_joint_count"
    return Status(int(msg.utime), state, tau, int(msg.robot_utime), int(msg.robot_mode))


def read_command(data: bytes, n: int) -> Command | str:
    """The command in ``data``, or why it is refused outright (malformed, wrong joint count,
    not a torque command). A non-finite torque is returned with ``tau`` None and its refusal:
    the device then applies zero torque.

    Args:
        data: The message's bytes.
        n: The arm's joint count.

    Returns:
        The command, or the refusal's key.
    """
    try:
        msg = lcmt_panda_command.decode(data)
    except Exception:  # the message's own decoder: a wrong fingerprint or a short buffer
        return "malformed"
    if msg.num_joint_torque != n:
        return "wrong_joint_count"
    if msg.control_mode_expected != TORQUE_MODE:
        return "wrong_mode"
    tau = np.array(msg.joint_torque, dtype=float)
    if not all(math.isfinite(x) for x in tau):
        return Command(int(msg.utime), None, "non_finite")
    return Command(int(msg.utime), tau)
