"""`satfault init`: a scenario written from a URDF runs as written, on every bundled arm and
on test-made description packages (a package.xml of another name, STL collision meshes, a
<mimic> finger pair locked with --lock, a free root); its path passes the checks it states;
an existing file is never replaced in silence."""

from __future__ import annotations

import dataclasses as dc
import json
import re

import numpy as np
import pytest
from conftest import assert_one_line_error as _assert_one_line_error
from conftest import satfault
from test_description_packages import make_arm

from satfault_drake import init
from satfault_drake.checks import REACH_TOL, desired_joint_path
from satfault_drake.cli import main
from satfault_drake.robot import RobotModel
from satfault_drake.scenario import load_scenario
from satfault_drake.systems.desired_trajectory import desired, trajectory_arrays

MODELS = "package://satfault_drake/models"
BUNDLED = {
    "two_link": "ee",
    "three_link_planar": "ee",
    "touch": "ee",
    "ur5e": "tool0",
    "iiwa14": "iiwa_link_ee",
}
# A generated file's run in the tests: long enough for the controller's first samples, the
# fault's onset moved into it.
SHORT = ("--set", "duration=0.2", "--set", "actuator.fault_onset=0.1", "--quiet")


def assert_one_line_error(stderr: str, *needles: str) -> None:
    """The one-line error, after Drake's warnings about the test arm's <safety_controller>."""
    lines = [line for line in stderr.splitlines() if not line.startswith("WARNING:drake:")]
    _assert_one_line_error("\n".join(lines), *needles)


@dc.dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def cli(capsys):  # noqa: ANN001, ANN201
    """The `satfault` command run in this process (no interpreter to start): its exit status
    and what it printed."""

    def call(*args: object) -> Result:
        code = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return Result(code, out, err)

    return call


def _init(cli, tmp_path, *args: str, name: str = "s.yaml"):  # noqa: ANN001, ANN202
    out = tmp_path / name
    return cli("init", *args, "--out", out), out


def _run(cli, tmp_path, scenario) -> dict:  # noqa: ANN001
    r = cli("run", scenario, *SHORT, "--out", tmp_path / "run")
    assert r.returncode == 0, r.stderr
    return json.loads((tmp_path / "run" / "summary.json").read_text())


def _assert_commented(text: str) -> None:
    """Every field of the file comes after a comment line of its own."""
    lines = text.splitlines()
    fields = [k for k, line in enumerate(lines) if re.match(r"^\s*\w+:", line)]
    assert len(fields) > 40
    for k in fields:
        assert lines[k - 1].lstrip().startswith("#"), lines[k]


def _assert_written_as_stated(out, robot_fields: dict | None = None) -> None:  # noqa: ANN001
    """The sizes, Θ̂(0) = 0.8 Θ, ū the URDF's, the start on the path, the path's checks."""
    text = out.read_text()
    _assert_commented(text)
    scenario = load_scenario(out)
    robot = RobotModel(scenario.robot)
    n, p, w = robot.n, robot.p, robot.w
    assert len(scenario.initial.q) == n and len(scenario.trajectory.center) == p
    assert len(scenario.controller.gains.Gamma) == w == len(scenario.initial.theta_hat)
    np.testing.assert_allclose(scenario.initial.theta_hat, 0.8 * robot.theta_true, rtol=1e-3)
    _, missing = init._effort_limits(robot)
    if not missing:
        assert scenario.actuator.u_max == robot.effort_limits()
    q0 = np.asarray(scenario.initial.q)
    x_d0 = desired(0.0, *trajectory_arrays(scenario.trajectory))[0]
    np.testing.assert_allclose(x_d0, robot.ee_position(q0), atol=2e-6)
    # the checks the file states, made again here along the pre-run checks' points
    path = desired_joint_path(scenario, robot)
    assert np.all(path.residual <= REACH_TOL)
    assert max(robot.jacobian_condition(q) for q in path.q) <= init.MAX_PATH_CONDITION
    _, lower, upper = robot.joint_limits()
    limited = np.isfinite(lower) & np.isfinite(upper)
    span = np.where(limited, upper - lower, 1.0)
    margin = np.where(limited, np.minimum(path.q - lower, upper - path.q) / span, 1.0)
    assert margin.min() >= init.LIMIT_MARGIN
    for field, value in (robot_fields or {}).items():
        assert getattr(scenario.robot, field) == value


@pytest.mark.parametrize("arm", sorted(BUNDLED))
def test_init_writes_a_scenario_that_runs_as_written_on_each_bundled_arm(cli, tmp_path, arm):
    r, out = _init(cli, tmp_path, "--urdf", f"{MODELS}/{arm}.urdf", "--ee", BUNDLED[arm])
    assert r.returncode == 0, r.stderr
    assert f"satfault run {out}" in r.stdout
    _assert_written_as_stated(out)
    summary = _run(cli, tmp_path, out)
    assert summary["status"] == "completed"
    assert summary["metrics"]["max_e"] < 0.02  # the start is on the path
    assert all(v["beyond"] == 0.0 for v in summary["joint_limits"].values())


def test_a_generated_two_link_scenario_tracks_as_written(tmp_path):
    # The real commands, one after the other; the file's first 5 s (its 20 % fault on both
    # joints from t = 2 s), the error's mean over the last third.
    out = tmp_path / "two_link.yaml"
    r = satfault("init", "--urdf", f"{MODELS}/two_link.urdf", "--ee", "ee", "--out", out)
    assert r.returncode == 0, r.stderr
    run = satfault("run", out, "--set", "duration=5", "--quiet", "--out", tmp_path / "run")
    assert run.returncode == 0, run.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["t_end"] == 5.0
    metrics = summary["metrics"]
    assert metrics["mean_e_tail"] < 5e-4
    assert metrics["mean_e_tail"] < 0.1 * metrics["max_e"]


def test_init_on_a_description_package_of_another_name_with_stl_collisions(cli, tmp_path):
    urdf = make_arm(tmp_path, package="acme_arm_description", folder="robots_share")
    r, out = _init(cli, tmp_path, "--urdf", str(urdf), "--ee", "tool")
    assert r.returncode == 0, r.stderr
    text = " ".join(line.lstrip("# ") for line in out.read_text().splitlines())
    assert "package 'robots_share' mapped to" in text
    assert "<collision> element(s) ignored" in text
    _assert_written_as_stated(out, {"actuate": "all_joints", "task_axes": [0, 1, 2]})
    summary = _run(cli, tmp_path, out)
    assert summary["status"] == "completed"
    assert "robots_share" in summary["robot_notes"]


def test_init_locks_a_mimic_finger_pair_and_refuses_it_unlocked(cli, tmp_path):
    urdf = make_arm(tmp_path, fingers=True)
    r, out = _init(cli, tmp_path, "--urdf", str(urdf), "--ee", "tool")
    assert r.returncode == 2
    assert_one_line_error(r.stderr, "'finger_joint2' is a <mimic>", "--lock finger_joint1=VALUE")
    assert not out.exists()
    locks = ("--lock", "finger_joint1=0.02", "--lock", "finger_joint2=0.02")
    r, out = _init(cli, tmp_path, "--urdf", str(urdf), "--ee", "tool", *locks)
    assert r.returncode == 0, r.stderr
    _assert_written_as_stated(out, {"lock_joints": {"finger_joint1": 0.02, "finger_joint2": 0.02}})
    assert _run(cli, tmp_path, out)["status"] == "completed"


def test_init_welds_a_free_root_itself_or_as_told(cli, tmp_path):
    urdf = make_arm(tmp_path, floating=True)
    r, out = _init(cli, tmp_path, "--urdf", str(urdf), "--ee", "tool")
    assert r.returncode == 0, r.stderr
    assert "found free in the URDF" in out.read_text()
    _assert_written_as_stated(out, {"base_link": "base"})
    assert _run(cli, tmp_path, out)["status"] == "completed"
    r, out = _init(
        cli, tmp_path, "--urdf", str(urdf), "--ee", "tool", "--base-link", "link9", name="b.yaml"
    )
    assert r.returncode == 2
    assert_one_line_error(r.stderr, "robot.base_link: 'link9'", "no such link")
    assert not out.exists()


def test_init_takes_the_users_pose_axes_and_law(cli, tmp_path):
    urdf = make_arm(tmp_path)
    args = ("--urdf", str(urdf), "--ee", "tool", "--q0", "0.2,0.6,-1.0", "--task-axes", "xz")
    r, out = _init(cli, tmp_path, *args, "--law", "aux")
    assert r.returncode == 0, r.stderr
    scenario = load_scenario(out)
    assert scenario.initial.q == [0.2, 0.6, -1.0]
    assert scenario.robot.task_axes == [0, 2] and scenario.controller.law == "aux"
    assert "the user's --q0" in out.read_text()


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (("--q0", "0.1,0.2"), ("--q0", "3 joint positions")),
        (("--law", "pid"), ("--law: 'pid' is not allowed", "ideal, aux, proposed")),
        (("--task-axes", "0,3"), ("--task-axes", "distinct world axes 0, 1, 2")),
        (("--lock", "j3"), ("--lock: 'j3' is not allowed", "JOINT=VALUE")),
        (("--lock", "j3=9"), ("robot.lock_joints.j3: 9.0 is not allowed", "limits")),
        (("--ee", "nowhere"), ("robot.end_effector_frame: 'nowhere'",)),
    ],
)
def test_bad_options_are_refused_in_one_line_and_nothing_is_written(cli, tmp_path, args, needles):
    urdf = make_arm(tmp_path)
    base = ["--urdf", str(urdf), "--ee", "tool"]
    if args[0] == "--ee":
        base = base[:2]
    r, out = _init(cli, tmp_path, *base, *args)
    assert r.returncode == 2
    assert_one_line_error(r.stderr, *needles)
    assert not out.exists()


def test_an_existing_file_is_replaced_only_with_force(cli, tmp_path):
    urdf = make_arm(tmp_path)
    out = tmp_path / "mine.yaml"
    out.write_text("# the user's own scenario\n")
    r = cli("init", "--urdf", urdf, "--ee", "tool", "--out", out)
    assert r.returncode == 2
    assert_one_line_error(r.stderr, "already exists", "--force")
    assert out.read_text() == "# the user's own scenario\n"
    r = cli("init", "--urdf", urdf, "--ee", "tool", "--out", out, "--force")
    assert r.returncode == 0, r.stderr
    assert out.read_text().startswith("# Written by `satfault init`")
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_a_package_uri_is_resolved_through_package_path(cli, tmp_path):
    urdf = make_arm(tmp_path)
    share = urdf.parent.parent
    uri = "package://acme_arm_description/urdf/acme.urdf"
    r, out = _init(cli, tmp_path, "--urdf", uri, "--ee", "tool")
    assert r.returncode == 2
    assert_one_line_error(r.stderr, "--urdf", "--package-path")
    r, out = _init(cli, tmp_path, "--urdf", uri, "--ee", "tool", "--package-path", str(share))
    assert r.returncode == 0, r.stderr
    assert load_scenario(out).robot.urdf == str(urdf.resolve())


def _fake_run(scenario, seconds: float = 2.0) -> dict:  # noqa: ANN001
    """A log of the scenario's sizes (no simulation): what the figures are drawn from."""
    robot = RobotModel(scenario.robot)
    t = np.arange(0.0, seconds, 0.01)
    n, p, w = robot.n, robot.p, robot.w
    rng = np.random.default_rng(3)
    wave = np.sin(np.outer(t, np.arange(1, n + 1)))
    x_d = desired(0.0, *trajectory_arrays(scenario.trajectory))[0] + 0.05 * np.sin(t)[:, None]
    return {
        "t": t,
        "q": np.asarray(scenario.initial.q) + 0.2 * wave,
        "v": wave,
        "x": x_d + 1e-3 * np.cos(t)[:, None],
        "x_d": x_d,
        "e": 1e-3 * np.cos(t)[:, None] * np.ones(p),
        "s": wave,
        "tau_cmd": 50 * wave * np.asarray(scenario.actuator.u_max) / 100,
        "tau_applied": 40 * wave * np.asarray(scenario.actuator.u_max) / 100,
        "xi": 0.1 * wave,
        "theta_hat": robot.theta_true * (1 + 0.2 * rng.normal(size=(t.size, w)).cumsum(0) / 50),
        "delta_hat": 0.1 * (1 + wave),
        "V": np.exp(-t),
    }


def test_the_quick_look_lays_out_a_7_joint_run_without_a_warning(tmp_path):
    import warnings

    from satfault_drake.plotting import fig_quick_look, save_figure

    scenario = load_scenario("iiwa14_proposed_sat_fault")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # constrained_layout's "axes sizes collapsed" among them
        fig = fig_quick_look(_fake_run(scenario), scenario)
        save_figure(fig, tmp_path / "q.png")
    titles = [a.get_title() for a in fig.axes]
    for plane in ("xy", "xz", "yz"):  # the 3-D task as its three projections
        assert f"path in the {plane} plane" in titles
    theta = next(a for a in fig.axes if "parameter estimate" in a.get_title())
    assert theta.get_legend() is None  # not 29 entries: a heat strip, one row each
    assert any("w = 29 parameters" in text.get_text() for text in theta.texts)
    (strip,) = theta.images
    assert strip.get_array().shape == (29, 200) and np.abs(strip.get_array()).max() <= 1.0
    renderer = fig.canvas.get_renderer()
    panels = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    assert len(panels) == 14  # 3 projections, 3 coordinates, e, V, q, 2 torques, ξ, δ̂, Θ̂
    boxes = [a.get_tightbbox(renderer) for a in panels]
    for a in panels:
        assert a.get_position().width > 0.05 and a.get_position().height > 0.03
    # no two panels' drawn extents (titles, labels, legends) overlap
    for i, b in enumerate(boxes):
        for c in boxes[i + 1 :]:
            overlap_w = min(b.x1, c.x1) - max(b.x0, c.x0)
            overlap_h = min(b.y1, c.y1) - max(b.y0, c.y0)
            assert overlap_w <= 1 or overlap_h <= 1
