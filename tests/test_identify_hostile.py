"""`satfault identify` on logs made to be hard (issue 27, items 13, 14, 17 and 18).

The logs are synthetic, written in the project's log format (log.npz with t, q, v,
tau_applied, and the scenario.yaml of diagrams/two_link_identify_excitation.yaml): a joint-space
Fourier motion of the two-link arm, 4 s logged at 100 Hz, its torque Drake's own inverse
dynamics M(q)q̈ + C(q, q̇)q̇ + G(q) (robot.mass_matrix, bias_term, gravity: the plant, not the
regressor identify fits). On it:

- a fast start transient: a 35 Hz oscillation decaying in 0.04 s (hundreds of N·m within a
  log period), sampled exactly but not resolved by the 100 Hz log;
- an unexplained log: the torque includes a joint friction the arm's model does not have;
- a saturated log: the arm driven under a clipped torque (RK4 at 2 ms of M q̈ = τ − C q̇ − G),
  2 s.

Accuracy is judged per component, as in tests/test_identify.py: |Θ̂_i − Θ_i| ≤ 1 % of |Θ_i|.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from conftest import assert_one_line_error, satfault, scenario_path

from satfault_drake import identify
from satfault_drake.cli import main
from satfault_drake.robot import RobotModel
from satfault_drake.scenario import load_scenario

SCENARIO = scenario_path("two_link_identify_excitation")
DURATION, PERIOD = 4.0, 0.01
# q = q0 + Σ a sin(ω t + φ) per joint [rad, rad/s]: two frequencies a joint, none shared.
Q0 = np.array([-0.0088855700, 1.6709543700])
AMPLITUDE = np.array([[0.5, 0.25], [0.4, 0.2]])
FREQUENCY = np.array([[1.3, 3.1], [1.9, 4.3]])
PHASE = np.array([[0.0, 0.7], [1.2, 2.1]])
# The start transient: A e^{−t/T} sin(Ω t) on each joint.
FAST_AMPLITUDE, FAST_DECAY, FAST_RATE = np.array([0.004, 0.006]), 0.04, 2 * math.pi * 35.0
TOLERANCE = 0.01


def motion(t: np.ndarray, fast: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, q̇, q̈) of the exciting motion at t, with or without the start transient."""
    arg = FREQUENCY[None] * t[:, None, None] + PHASE[None]
    q = Q0 + (AMPLITUDE * np.sin(arg)).sum(axis=2)
    v = (AMPLITUDE * FREQUENCY * np.cos(arg)).sum(axis=2)
    a = -(AMPLITUDE * FREQUENCY**2 * np.sin(arg)).sum(axis=2)
    if fast:
        e = np.exp(-t / FAST_DECAY)[:, None]
        s, c = np.sin(FAST_RATE * t)[:, None], np.cos(FAST_RATE * t)[:, None]
        k, w = 1.0 / FAST_DECAY, FAST_RATE
        q = q + FAST_AMPLITUDE * e * s
        v = v + FAST_AMPLITUDE * e * (w * c - k * s)
        a = a + FAST_AMPLITUDE * e * ((k * k - w * w) * s - 2 * k * w * c)
    return q, v, a


def inverse_dynamics(robot: RobotModel, q, v, a) -> np.ndarray:
    """M(q)q̈ + C(q, q̇)q̇ + G(q) per sample, from the plant."""
    return np.array(
        [
            robot.mass_matrix(qk) @ ak + robot.bias_term(qk, vk) + robot.gravity(qk)
            for qk, vk, ak in zip(q, v, a, strict=True)
        ]
    )


def write_log(folder, t, q, v, tau, u_max: str = "[.inf, .inf]"):
    """A run folder as `satfault run` leaves it, for what identify reads."""
    folder.mkdir()
    np.savez(folder / "log.npz", t=t, q=q, v=v, tau_applied=tau)
    text = SCENARIO.read_text()
    assert "u_max: [.inf, .inf]" in text
    (folder / "scenario.yaml").write_text(text.replace("u_max: [.inf, .inf]", f"u_max: {u_max}"))
    return folder


def simulate_clipped(robot: RobotModel, u_max: np.ndarray, duration: float) -> dict:
    """The arm following the motion under τ = clip(ID(desired) + PD, ±u_max), RK4 at 2 ms,
    logged every 10 ms: tau_applied (clipped) and tau_cmd (the command before the clip)."""
    step = 2e-3
    every = round(PERIOD / step)
    kp, kd = 400.0, 40.0
    count = round(duration / step)

    def command(t: float, x: np.ndarray) -> np.ndarray:
        qd, vd, ad = (m[0] for m in motion(np.array([t]), fast=False))
        ff = inverse_dynamics(robot, [qd], [vd], [ad])[0]
        return ff + kp * (qd - x[:2]) + kd * (vd - x[2:])

    def rate(t: float, x: np.ndarray) -> np.ndarray:
        q, v = x[:2], x[2:]
        tau = np.clip(command(t, x), -u_max, u_max)
        bias = robot.bias_term(q, v) + robot.gravity(q)
        return np.concatenate([v, np.linalg.solve(robot.mass_matrix(q), tau - bias)])

    q0, v0, _ = (m[0] for m in motion(np.array([0.0]), fast=False))
    x = np.concatenate([q0, v0])
    rows = []
    for i in range(count + 1):
        t = i * step
        if i % every == 0:
            cmd = command(t, x)
            rows.append((t, x.copy(), cmd, np.clip(cmd, -u_max, u_max)))
        if i == count:
            break
        k1 = rate(t, x)
        k2 = rate(t + step / 2, x + step / 2 * k1)
        k3 = rate(t + step / 2, x + step / 2 * k2)
        k4 = rate(t + step, x + step * k3)
        x = x + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    states = np.array([r[1] for r in rows])
    return {
        "t": np.array([r[0] for r in rows]),
        "q": states[:, :2],
        "v": states[:, 2:],
        "tau_cmd": np.array([r[2] for r in rows]),
        "tau_applied": np.array([r[3] for r in rows]),
    }


@pytest.fixture(scope="module")
def robot():
    return RobotModel(load_scenario(SCENARIO).robot)


@pytest.fixture(scope="module")
def logs(robot, tmp_path_factory):
    """The run folders: smooth, fast start, unexplained (friction); and their truth."""
    base = tmp_path_factory.mktemp("hostile_logs")
    t = np.arange(round(DURATION / PERIOD) + 1) * PERIOD
    q, v, a = motion(t, fast=False)
    tau = inverse_dynamics(robot, q, v, a)
    qf, vf, af = motion(t, fast=True)
    tau_fast = inverse_dynamics(robot, qf, vf, af)
    friction = np.array([2.0, 1.0]) * v + np.array([3.0, 1.5]) * np.tanh(v / 0.05)
    return {
        "smooth": write_log(base / "smooth", t, q, v, tau),
        "fast": write_log(base / "fast", t, qf, vf, tau_fast),
        "friction": write_log(base / "friction", t, q, v, tau + friction),
        "tau": tau,
        "tau_fast": tau_fast,
        "friction_torque": friction,
    }


def satfault_identify(capsys, *args, real: bool = False) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of `satfault identify ARGS`: in this process (cli.main,
    every warning recorded and failing the call), or ``real``, the command as a subprocess."""
    if real:
        result = satfault("identify", *args)
        assert "Warning" not in result.stderr, result.stderr
        return result.returncode, result.stdout, result.stderr
    capsys.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        status = main(["identify", *map(str, args)])
    out, err = capsys.readouterr()
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], caught
    return status, out, err


def identified(capsys, folder, tmp_path, *args, real: bool = False) -> tuple[dict, str]:
    out = tmp_path / "theta.json"
    status, stdout, stderr = satfault_identify(
        capsys, folder, "--out", out, "--force", *args, real=real
    )
    assert status == 0, stderr
    return json.loads(out.read_text(), parse_constant=_no_constant), stdout


def _no_constant(name: str):
    raise AssertionError(f"{name} in the JSON")


def refused(capsys, folder, tmp_path, *args, status=2, needles=(), real=False) -> str:
    out = tmp_path / "refused.json"
    before = sorted(tmp_path.iterdir())
    code, _, stderr = satfault_identify(capsys, folder, "--out", out, *args, real=real)
    assert code == status, stderr
    assert_one_line_error(stderr, *needles)
    assert sorted(tmp_path.iterdir()) == before  # nothing written, no temporary left
    return stderr


def assert_right(data: dict, robot: RobotModel) -> None:
    theta = np.array(data["theta"])
    error = np.abs(theta - robot.theta_true) / np.abs(robot.theta_true)
    assert error.max() <= TOLERANCE, error


# --------------------------------------------------------------------------------------------
# Item 17: a wrong answer in silence.


def test_the_made_logs_are_what_they_claim(logs, robot):
    # The torque is the plant's, which the fitted regressor reproduces (cross-check of Drake's
    # inverse dynamics against the analytic regressor at the true Θ).
    smooth = np.load(logs["smooth"] / "log.npz")
    k = np.arange(0, smooth["t"].size, 37)
    tau_y = np.array(
        [
            robot.Y(q, v, v, a) @ robot.theta_true
            for q, v, a in zip(*motion(smooth["t"][k], False), strict=True)
        ]
    )
    np.testing.assert_allclose(tau_y, logs["tau"][k], rtol=0, atol=1e-9 * np.abs(tau_y).max())
    # The start transient: tens of times the motion's torque, changing within a log period,
    # and gone (under 0.5 N·m) after 0.3 s.
    assert np.abs(np.diff(logs["tau_fast"], axis=0)).max() > 10 * np.abs(logs["tau"]).max()
    late = smooth["t"] > 0.3
    assert np.abs(logs["tau_fast"][late] - logs["tau"][late]).max() < 0.5
    # The friction is a tenth of the torque or more.
    assert np.linalg.norm(logs["friction_torque"]) > 0.1 * np.linalg.norm(logs["tau"])


def test_a_fast_start_transient_is_excluded_and_theta_is_right(capsys, logs, robot, tmp_path):
    for method in identify.METHODS:
        data, stdout = identified(capsys, logs["fast"], tmp_path, "--method", method)
        assert_right(data, robot)
        first = data["excluded"][0]
        assert first["t_from"] == 0.0 and 0.1 <= first["t_to"] <= 0.5, data["excluded"]
        assert identify.REASON_MOTION in first["reasons"]
        assert identify.REASON_TORQUE in first["reasons"]
        assert data["excluded_fraction"] <= 0.5 / DURATION
        assert "excluded 0-" in stdout and "of the log" in stdout
        assert data["residual_relative"] <= identify.MAX_RESIDUAL


def test_the_same_log_kept_whole_gives_a_wrong_theta(capsys, logs, robot, tmp_path):
    # What the default exclusion prevents: with --exclude none the 0.3 s transient biases Θ̂
    # by more than 10 % on some component, though its residual stays under MAX_RESIDUAL.
    data, _ = identified(capsys, logs["fast"], tmp_path, "--exclude", "none")
    error = np.abs(np.array(data["theta"]) - robot.theta_true) / np.abs(robot.theta_true)
    assert error.max() > 0.1, error
    assert data["excluded"] == []


def test_the_smooth_log_excludes_nothing_and_is_right(capsys, logs, robot, tmp_path):
    for method in identify.METHODS:
        data, stdout = identified(capsys, logs["smooth"], tmp_path, "--method", method)
        assert data["excluded"] == [] and data["excluded_fraction"] == 0.0
        assert "excluded" not in stdout
        assert_right(data, robot)


def test_a_log_the_model_cannot_explain_is_refused_with_exit_3(capsys, logs, tmp_path):
    for method in identify.METHODS:
        refused(
            capsys,
            logs["friction"],
            tmp_path,
            "--method",
            method,
            status=3,
            needles=("does not explain the data", f"at most {identify.MAX_RESIDUAL:g}"),
            real=method == "momentum",
        )


def test_a_filtered_velocity_is_refused_and_positions_identify(capsys, logs, robot, tmp_path):
    # v as a device's first-order low-pass (10 Hz) would report it: lagging q everywhere.
    smooth = dict(np.load(logs["smooth"] / "log.npz"))
    alpha = 1 - math.exp(-2 * math.pi * 10.0 * PERIOD)
    v = smooth["v"].copy()
    for k in range(1, v.shape[0]):
        v[k] = v[k - 1] + alpha * (smooth["v"][k] - v[k - 1])
    folder = write_log(tmp_path / "filtered", smooth["t"], smooth["q"], v, smooth["tau_applied"])
    refused(
        capsys,
        folder,
        tmp_path,
        status=3,
        needles=("q and v disagree", "is not resolved", "--velocity positions"),
    )
    data, _ = identified(capsys, folder, tmp_path, "--velocity", "positions")
    assert_right(data, robot)


@pytest.fixture(scope="module")
def clipped(robot, logs):
    """(u_max, the 2 s log of the arm under a torque clipped at it): u_max 95 % of the
    motion's largest torque on each joint."""
    u_max = 0.95 * np.abs(logs["tau"]).max(axis=0)
    return u_max, simulate_clipped(robot, u_max, 2.0)


def test_a_saturated_log_excludes_the_clipped_stretches_and_is_right(
    capsys, clipped, robot, tmp_path
):
    u_max, log = clipped
    at = (np.abs(log["tau_applied"]) >= u_max * (1 - 1e-12)).any(axis=1)
    assert 0.05 < at.mean() < 0.4, at.mean()  # the log is saturated part of the time
    limits = f"[{float(u_max[0])!r}, {float(u_max[1])!r}]"
    folder = write_log(tmp_path / "sat", log["t"], log["q"], log["v"], log["tau_applied"], limits)
    data, stdout = identified(capsys, folder, tmp_path)
    assert_right(data, robot)
    assert any(identify.REASON_SATURATED in s["reasons"] for s in data["excluded"])
    assert "torque at its limit" in stdout
    for k in np.flatnonzero(at):  # every clipped sample lies in an excluded stretch
        assert any(s["t_from"] <= log["t"][k] <= s["t_to"] for s in data["excluded"])
    # A device that logs its command, not the clipped torque the arm received: the stretches
    # at or beyond the limit are excluded and the estimate right; kept whole, it is refused.
    device = write_log(tmp_path / "cmd", log["t"], log["q"], log["v"], log["tau_cmd"], limits)
    data, _ = identified(capsys, device, tmp_path)
    assert_right(data, robot)
    refused(capsys, device, tmp_path, "--exclude", "none", status=3, needles=("relative residual",))


# --------------------------------------------------------------------------------------------
# Items 13, 14, 18: every number bounded by the log before it is used.


@pytest.mark.parametrize("window", ["1e-10", "1e-8", "0.015", "5", "1e308"])
def test_window_is_bounded_by_the_log_before_allocating(capsys, logs, tmp_path, window):
    refused(
        capsys,
        logs["smooth"],
        tmp_path,
        "--method",
        "energy",
        "--window",
        window,
        needles=("--window", "from 0.02 to 4 s"),
    )


def test_window_at_its_bounds_works(capsys, logs, robot, tmp_path):
    data, _ = identified(capsys, logs["smooth"], tmp_path, "--method", "energy", "--window", "0.02")
    assert_right(data, robot)
    assert data["rows"] == round(DURATION / 0.02)


@pytest.mark.parametrize("smooth", ["1e308", "1e300", "2.5", "nan", "inf", "-1"])
def test_smooth_is_bounded_by_the_log(capsys, logs, tmp_path, smooth):
    refused(
        capsys,
        logs["smooth"],
        tmp_path,
        "--velocity",
        "positions",
        "--smooth",
        smooth,
        needles=("--smooth",),
    )


def test_a_valid_smooth_writes_only_finite_numbers(capsys, logs, robot, tmp_path):
    data, _ = identified(
        capsys, logs["smooth"], tmp_path, "--velocity", "positions", "--smooth", "0.03"
    )
    assert_right(data, robot)
    # At the largest half-width the fit is a parabola over the whole log: refused, not NaN.
    refused(
        capsys,
        logs["smooth"],
        tmp_path,
        "--velocity",
        "positions",
        "--smooth",
        "2",
        status=3,
        needles=("relative residual",),
    )


@pytest.mark.parametrize("lam", ["1e308", "1e3", "0.5", "1e-300"])
def test_lambda_is_bounded_and_named(capsys, logs, tmp_path, lam):
    stderr = refused(
        capsys,
        logs["smooth"],
        tmp_path,
        "--lambda",
        lam,
        needles=("--lambda", "from 0.75 to 100 /s"),
        real=lam == "1e308",
    )
    assert "excitation" not in stderr


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--max-condition", "inf"], "--max-condition"),
        (["--max-condition", "1e300"], "--max-condition"),
        (["--max-residual", "0"], "--max-residual"),
        (["--max-residual", "nan"], "--max-residual"),
        (["--start", "nan"], "--start"),
        (["--start", "1e308"], "--start"),
    ],
)
def test_the_other_numbers_are_bounded(capsys, logs, tmp_path, args, needle):
    refused(capsys, logs["smooth"], tmp_path, *args, needles=(needle,))


def test_huge_values_in_a_log_are_refused_without_warnings(capsys, logs, tmp_path):
    # A log of a non-physical run (finite, but its products overflow): no RuntimeWarning.
    smooth = dict(np.load(logs["smooth"] / "log.npz"))
    folder = write_log(
        tmp_path / "huge", smooth["t"], smooth["q"], smooth["v"] * 1e200, smooth["tau_applied"]
    )
    refused(capsys, folder, tmp_path, status=3, needles=(str(folder / "log.npz"),))
