"""Robot-description packages as labs have them: package:// names no package.xml declares,
a package.xml found up the URDF's folders, STL collision meshes, a <mimic> finger pair locked
with robot.lock_joints, a free root, Drake's parse warnings once each, and the joints'
excursions against their limits in summary.json.

:func:`make_arm` writes such a package (a 3-joint arm, optionally with two fingers); the
init tests (tests/test_init.py) use it too.
"""

from __future__ import annotations

import json
import logging
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_one_line_error, satfault
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from satfault_drake.robot import RobotModel, add_robot, prepare_urdf, upstream_packages
from satfault_drake.scenario import RobotConfig, ScenarioError, load_scenario
from satfault_drake.simulate import joint_limit_report, run_simulation

OBJ = "v 0 0 0\nv 0.02 0 0\nv 0 0.02 0\nv 0 0 0.02\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n"


def _stl(path: Path) -> None:
    """A binary STL tetrahedron (the format Drake's convex hull refuses)."""
    corners = [(0, 0, 0), (0.02, 0, 0), (0, 0.02, 0), (0, 0, 0.02)]
    faces = [(0, 1, 2), (0, 2, 3), (0, 3, 1), (1, 3, 2)]
    data = b"\0" * 80 + struct.pack("<I", len(faces))
    for face in faces:
        data += struct.pack("<3f", 0, 0, 0)
        data += b"".join(struct.pack("<3f", *corners[k]) for k in face) + b"\0\0"
    path.write_bytes(data)


def _link(name: str, mass: float, com: str, visual: str, collision: str) -> str:
    return (
        f'<link name="{name}"><inertial><origin xyz="{com}"/><mass value="{mass}"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.005"/></inertial>'
        f'<visual><geometry><mesh filename="{visual}"/></geometry></visual>'
        f'<collision><geometry><mesh filename="{collision}"/></geometry></collision></link>\n'
    )


def _joint(name, kind, parent, child, xyz, axis, lower, upper, effort, extra=""):  # noqa: ANN001, ANN202
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>'
        f'<limit lower="{lower}" upper="{upper}" effort="{effort}" velocity="2.0"/>'
        f'<safety_controller k_position="100" k_velocity="40" soft_lower_limit="{lower}" '
        f'soft_upper_limit="{upper}"/>{extra}</joint>\n'
    )


def make_arm(
    root: Path,
    *,
    package: str = "acme_arm_description",
    folder: str | None = None,
    fingers: bool = False,
    floating: bool = False,
) -> Path:
    """A description package under ``root/share/FOLDER`` and the path of its URDF.

    A 3-joint arm (a vertical axis, then two pitch joints, 0.3 m and 0.25 m links) with OBJ
    visual and STL collision meshes, each joint a <safety_controller>. Its package.xml names
    ``package``; its URIs name ``folder`` (default: the package). ``fingers`` adds two
    prismatic fingers, the second a <mimic> of the first; ``floating`` leaves the root link
    ``base`` free (no joint to the world).
    """
    folder = folder or package
    share = root / "share" / folder
    (share / "meshes").mkdir(parents=True, exist_ok=True)
    (share / "urdf").mkdir(parents=True, exist_ok=True)
    (share / "package.xml").write_text(
        f'<?xml version="1.0"?><package format="2"><name>{package}</name><version>1.0.0'
        '</version><description>t</description><maintainer email="a@b.c">a</maintainer>'
        "<license>BSD</license></package>"
    )
    (share / "meshes" / "link.obj").write_text(OBJ)
    _stl(share / "meshes" / "link.stl")
    v, c = f"package://{folder}/meshes/link.obj", f"package://{folder}/meshes/link.stl"
    text = '<?xml version="1.0"?>\n<robot name="acme">\n'
    if not floating:
        text += (
            '<link name="world"/><joint name="world_joint" type="fixed"><parent link="world"/>'
            '<child link="base"/></joint>\n'
        )
    text += _link("base", 2.0, "0 0 0.05", v, c) + _link("link1", 1.5, "0 0 0.1", v, c)
    text += _link("link2", 1.0, "0.15 0 0", v, c) + _link("link3", 0.6, "0.12 0 0", v, c)
    text += '<link name="tool"/>\n'
    text += _joint("j1", "revolute", "base", "link1", "0 0 0.1", "0 0 1", -2.9, 2.9, 40)
    text += _joint("j2", "revolute", "link1", "link2", "0 0 0.2", "0 1 0", -2.0, 2.0, 40)
    text += _joint("j3", "revolute", "link2", "link3", "0.3 0 0", "0 1 0", -2.6, 2.6, 20)
    text += (
        '<joint name="tool_joint" type="fixed"><parent link="link3"/><child link="tool"/>'
        '<origin xyz="0.25 0 0"/></joint>\n'
    )
    if fingers:
        text += _link("finger_left", 0.05, "0 0.01 0", v, c)
        text += _link("finger_right", 0.05, "0 -0.01 0", v, c)
        text += _joint(
            "finger_joint1", "prismatic", "link3", "finger_left", "0.25 0 0", "0 1 0", 0, 0.04, 20
        )
        text += _joint(
            "finger_joint2", "prismatic", "link3", "finger_right", "0.25 0 0", "0 -1 0", 0,
            0.04, 20, '<mimic joint="finger_joint1"/>',
        )  # fmt: skip
    text += "</robot>\n"
    urdf = share / "urdf" / "acme.urdf"
    urdf.write_text(text)
    return urdf


def _config(urdf: Path, **fields: object) -> RobotConfig:
    base = dict(
        urdf=str(urdf),
        end_effector_frame="tool",
        task_axes=[0, 1, 2],
        regressor="from_urdf",
        actuate="all_joints",
    )
    return RobotConfig(**{**base, **fields})


def _geometry_plant(config: RobotConfig) -> tuple[MultibodyPlant, object]:
    """The plant with its SceneGraph, as the diagram and the replay parse the arm."""
    plant, scene_graph = AddMultibodyPlantSceneGraph(DiagramBuilder(), time_step=0.0)
    add_robot(plant, config)
    plant.Finalize()
    return plant, scene_graph


def test_a_uri_name_no_package_xml_declares_is_mapped_to_its_folder_and_said(tmp_path):
    urdf = make_arm(tmp_path, package="acme_arm_description", folder="robots_share")
    config = _config(urdf)
    prepared = prepare_urdf(config)
    folder = urdf.parent.parent.resolve()
    assert prepared.packages["robots_share"] == str(folder)
    assert prepared.packages["acme_arm_description"] == str(folder)  # its package.xml
    plant, scene_graph = _geometry_plant(config)
    inspector = scene_graph.model_inspector()
    visuals = plant.GetVisualGeometriesForBody(plant.GetBodyByName("link2"))
    assert len(visuals) == 1
    assert "link.obj" in str(inspector.GetShape(visuals[0]).source().path())
    robot = RobotModel(config)
    assert robot.n == 3
    assert "package 'robots_share' mapped to " in robot.notes
    assert robot.notes.startswith("robot.urdf: ") and "\n" not in robot.notes


def test_package_xml_files_are_found_up_the_urdfs_folders_when_the_text_is_rewritten(tmp_path):
    # The URIs name the package.xml's own package; the text is parsed from a string (its
    # collisions left out), so Drake cannot find the package from the file's folder itself.
    urdf = make_arm(tmp_path, package="acme_arm_description")
    deeper = urdf.parent / "variants"
    deeper.mkdir()
    moved = deeper / "acme.urdf"
    moved.write_text(urdf.read_text())
    found = upstream_packages(deeper)
    assert found == {"acme_arm_description": str(urdf.parent.parent)}
    prepared = prepare_urdf(_config(moved))
    assert not prepared.as_file
    assert not any("mapped" in note for note in prepared.notes)  # found, not guessed
    plant, _ = _geometry_plant(_config(moved))
    assert len(plant.GetVisualGeometriesForBody(plant.GetBodyByName("link1"))) == 1


def test_stl_collision_meshes_are_ignored_and_the_arm_loads_with_its_visuals(tmp_path):
    urdf = make_arm(tmp_path)
    from pydrake.multibody.parsing import Parser

    plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), time_step=0.0)
    with pytest.raises(Exception, match="stl"):  # Drake's own parse, collisions kept
        Parser(plant).AddModels(str(urdf))
    plant, _ = _geometry_plant(_config(urdf))
    bodies = [plant.GetBodyByName(n) for n in ("base", "link1", "link2", "link3")]
    assert sum(len(plant.GetCollisionGeometriesForBody(b)) for b in bodies) == 0
    assert sum(len(plant.GetVisualGeometriesForBody(b)) for b in bodies) == 4
    assert "4 <collision> element(s) ignored" in RobotModel(_config(urdf)).notes


def test_drakes_repeated_parse_warnings_are_printed_once_each(tmp_path, caplog):
    urdf = make_arm(tmp_path)
    caplog.set_level(logging.WARNING, logger="drake")
    for _ in range(3):  # the controller's model, the plant, the replay...
        RobotModel(_config(urdf))
    texts = [r.getMessage() for r in caplog.records if "safety_controller" in r.getMessage()]
    assert len(texts) == 1, texts
    assert "(3 times)" in texts[0] and str(urdf) in texts[0]


def test_an_unlocked_mimic_joint_is_refused_in_one_line_naming_it_and_the_fix(tmp_path):
    urdf = make_arm(tmp_path, fingers=True)
    with pytest.raises(ScenarioError) as err:
        RobotModel(_config(urdf))
    message = str(err.value)
    assert "\n" not in message
    assert "'finger_joint2' is a <mimic> of 'finger_joint1'" in message
    assert "robot.lock_joints: {finger_joint1: VALUE, finger_joint2: VALUE}" in message
    with pytest.raises(ScenarioError, match="finger_joint2"):  # the leader alone locked
        RobotModel(_config(urdf, lock_joints={"finger_joint1": 0.01}))
    # the follower locked, the leader left free: no coupling left, 4 joints
    assert RobotModel(_config(urdf, lock_joints={"finger_joint2": 0.01})).n == 4


def test_the_cli_refuses_an_unlocked_mimic_before_the_run(tmp_path):
    urdf = make_arm(tmp_path, fingers=True)
    scenario = tmp_path / "s.yaml"
    scenario.write_text(
        f"robot: {{urdf: {urdf}, end_effector_frame: tool, task_axes: [0, 1, 2],"
        " regressor: from_urdf, actuate: all_joints}\n"
    )
    r = satfault("run", scenario, "--out", tmp_path / "run")
    assert r.returncode == 2
    assert_one_line_error(r.stderr, "finger_joint2", "robot.lock_joints")
    assert not (tmp_path / "run").exists()


def _full_plant(urdf: Path) -> MultibodyPlant:
    """The arm with every joint free (the mimic element dropped): the reference for a lock."""
    text = urdf.read_text().replace('<mimic joint="finger_joint1"/>', "")
    plant = MultibodyPlant(0.0)  # (no SceneGraph: the meshes are not read)
    from pydrake.multibody.parsing import Parser

    parser = Parser(plant)
    parser.package_map().Add("acme_arm_description", str(urdf.parent.parent))
    parser.AddModelsFromString(text, "urdf")
    plant.Finalize()
    return plant


def test_locked_joints_are_welded_at_their_positions(tmp_path):
    # Cross-check: the locked arm's kinematics and mass matrix are the full arm's with the
    # locked joints held at their values (Drake's plant of the unlocked URDF).
    urdf = make_arm(tmp_path, fingers=True)
    locks = {"j3": 0.4, "finger_joint1": 0.03, "finger_joint2": 0.01}
    robot = RobotModel(
        _config(urdf, lock_joints=locks, task_axes=[0, 2], end_effector_frame="link3")
    )
    assert robot.n == 2
    full = _full_plant(urdf)
    context = full.CreateDefaultContext()
    q = np.array([0.3, -0.7])
    for name, value in {"j1": q[0], "j2": q[1], **locks}.items():
        full.GetJointByName(name).set_angle(context, value) if name[0] == "j" else (
            full.GetJointByName(name).set_translation(context, value)
        )
    robot._set_q(q)
    for body in ("tool", "finger_left", "finger_right"):
        mine = robot.plant.GetBodyByName(body).EvalPoseInWorld(robot._context)
        theirs = full.GetBodyByName(body).EvalPoseInWorld(context)
        np.testing.assert_allclose(mine.GetAsMatrix4(), theirs.GetAsMatrix4(), atol=1e-12)
    # the mass matrix of the two free joints: the full one's block (the rest held still)
    M = full.CalcMassMatrix(context)
    idx = [full.GetJointByName(n).velocity_start() for n in ("j1", "j2")]
    np.testing.assert_allclose(robot.mass_matrix(q), M[np.ix_(idx, idx)], atol=1e-12)
    J = full.CalcJacobianTranslationalVelocity(
        context,
        JacobianWrtVariable.kV,
        full.GetFrameByName("link3"),
        np.zeros(3),
        full.world_frame(),
        full.world_frame(),
    )
    np.testing.assert_allclose(robot.jacobian(q), J[[0, 2]][:, idx], atol=1e-12)
    assert "joint(s) locked: j3 = 0.4, finger_joint1 = 0.03, finger_joint2 = 0.01" in robot.notes


@pytest.mark.parametrize(
    ("locks", "needle"),
    [
        ({"j9": 0.0}, "no such joint; the URDF's: j1, j2, j3"),
        ({"j3": 3.0}, "within joint 'j3''s limits [-2.6, 2.6]"),
        ({"tool_joint": 0.0}, "a lock welds a revolute, continuous or prismatic joint"),
    ],
)
def test_a_lock_that_does_not_fit_the_urdf_is_refused_naming_its_field(tmp_path, locks, needle):
    urdf = make_arm(tmp_path)
    with pytest.raises(ScenarioError) as err:
        RobotModel(_config(urdf, lock_joints=locks))
    name = next(iter(locks))
    assert str(err.value).startswith(f"robot.lock_joints.{name}: ")
    assert needle in str(err.value)


def test_lock_joints_in_a_scenario_file_are_typed_and_checked(tmp_path):
    urdf = make_arm(tmp_path)
    head = f"robot: {{urdf: {urdf}, end_effector_frame: tool, lock_joints: "
    loaded = load_scenario(data=head + "{j3: 0.5}}\n")
    assert loaded.robot.lock_joints == {"j3": 0.5}
    for bad, needle in (("{j3: wide}", "robot.lock_joints.j3: expected a number"),
                        ("[j3]", "robot.lock_joints: expected a mapping")):  # fmt: skip
        with pytest.raises(ScenarioError, match=needle.replace(".", r"\.")):
            load_scenario(data=head + bad + "}\n")
    with pytest.raises(ScenarioError, match="robot.enforce_joint_limits: .*plant_time_step"):
        load_scenario(data=head + "{}, enforce_joint_limits: true}\n")


def test_a_free_root_is_welded_by_base_link(tmp_path):
    urdf = make_arm(tmp_path, floating=True)
    with pytest.raises(ScenarioError, match="robot.base_link"):
        RobotModel(_config(urdf))
    robot = RobotModel(_config(urdf, base_link="base"))
    assert robot.n == 3
    np.testing.assert_allclose(robot.ee_position(np.zeros(3)), [0.55, 0.0, 0.3], atol=1e-12)


def test_the_joint_limit_report_gives_each_excursion_and_one_warning():
    t = np.linspace(0.0, 1.0, 11)
    q = np.column_stack([0.1 * t, -3.0 - 0.4 * t, np.zeros_like(t)])
    lower, upper = np.array([-1.0, -3.0718, -np.inf]), np.array([1.0, 3.0718, np.inf])
    report, warning = joint_limit_report({"t": t, "q": q}, ["a", "b", "c"], lower, upper)
    assert report["a"]["beyond"] == 0.0 and report["a"]["first_t"] is None
    assert report["b"]["min_q"] == pytest.approx(-3.4)
    assert report["b"]["beyond"] == pytest.approx(3.4 - 3.0718)
    assert report["b"]["first_t"] == pytest.approx(0.2)  # -3.08 < -3.0718 first at t = 0.2
    assert report["c"]["lower"] is None and report["c"]["upper"] is None
    assert warning is not None and "\n" not in warning
    assert "q2 (b) reached -3.4 (limit -3.0718) from t = 0.2 s" in warning
    assert "q1" not in warning
    assert joint_limit_report({"t": t, "q": q[:, :1]}, ["a"], lower[:1], upper[:1])[1] is None


def test_a_run_reports_its_joints_against_their_limits_in_summary_json(tmp_path):
    # j2 starts 0.05 rad past its 2.0 rad limit (not enforced) and is held there
    urdf = make_arm(tmp_path)
    robot = RobotModel(_config(urdf))
    q0 = [0.0, 2.05, -1.2]
    center = ", ".join(repr(float(x)) for x in robot.ee_position(np.array(q0)))
    theta = ", ".join(repr(float(x)) for x in robot.theta_true)
    gamma = ", ".join("0.0001" for _ in robot.theta_true)
    scenario = tmp_path / "s.yaml"
    scenario.write_text(
        f"robot: {{urdf: {urdf}, end_effector_frame: tool, task_axes: [0, 1, 2],"
        " regressor: from_urdf, actuate: all_joints}\n"
        "backend: python\nduration: 0.2\n"
        f"trajectory: {{center: [{center}], rate: [0, 0, 0], amplitude: [0, 0, 0],"
        " frequency: [0, 0, 0], phase: [0, 0, 0]}\n"
        "controller: {law: ideal, gains: {K_s: [2.0, 2.0, 1.0], K_J: [1, 1, 1], K_P: [1, 1, 1],"
        f" K_xi: [3, 3, 3], lam: [5, 5, 5], Gamma: [{gamma}], Gamma_delta: [1, 1, 1]}}}}\n"
        "actuator: {u_max: [], delta: [0, 0, 0]}\n"
        f"initial: {{q: {q0}, v: [0, 0, 0], theta_hat: [{theta}], delta_hat: [0, 0, 0],"
        " xi: [0, 0, 0]}\n"
    )
    r = satfault("run", scenario, "--out", tmp_path / "run")
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    j2 = summary["joint_limits"]["j2"]
    assert (j2["lower"], j2["upper"]) == (-2.0, 2.0)
    assert j2["max_q"] > 2.0 and j2["beyond"] == pytest.approx(j2["max_q"] - 2.0)
    assert j2["first_t"] == 0.0
    assert summary["joint_limits"]["j1"]["beyond"] == 0.0
    warned = [line for line in r.stderr.splitlines() if "joint limits passed" in line]
    assert len(warned) == 1 and "q2 (j2)" in warned[0] and "q1" not in warned[0]
    assert summary["joint_limit_warning"] == warned[0].removeprefix("satfault: warning: ")
    assert summary["robot_notes"].startswith("robot.urdf: ")


def test_enforce_joint_limits_holds_a_falling_arm_at_its_limit_and_says_so(tmp_path):
    # The actuators too weak to hold the arm (ū = 0.01 N·m): it falls from j2 = -1.9 rad
    # towards its -2.0 rad limit. A discrete plant holds it there only when asked.
    urdf = make_arm(tmp_path)
    robot = RobotModel(_config(urdf))
    q0 = [0.0, -1.9, -0.5]
    center = ", ".join(repr(float(x)) for x in robot.ee_position(np.array(q0)))
    theta = ", ".join(repr(float(x)) for x in robot.theta_true)
    gamma = ", ".join("1e-9" for _ in robot.theta_true)

    def run(enforce: bool) -> dict:
        scenario = load_scenario(
            data=f"robot: {{urdf: {urdf}, end_effector_frame: tool, task_axes: [0, 1, 2],"
            " regressor: from_urdf, actuate: all_joints, plant_time_step: 0.001,"
            f" enforce_joint_limits: {str(enforce).lower()}}}\n"
            "backend: python\nduration: 0.4\ntime_model: {kind: sampled, period: 0.001}\n"
            "limits: {max_jacobian_condition: 1.0e12}\n"
            f"trajectory: {{center: [{center}], rate: [0, 0, 0], amplitude: [0, 0, 0],"
            " frequency: [0, 0, 0], phase: [0, 0, 0]}\n"
            "controller: {law: ideal, damping: 0.01, gains: {K_s: [2, 2, 1], K_J: [1, 1, 1],"
            f" K_P: [1, 1, 1], K_xi: [3, 3, 3], lam: [5, 5, 5], Gamma: [{gamma}],"
            " Gamma_delta: [1, 1, 1]}}\n"
            "actuator: {u_max: [0.01, 0.01, 0.01], delta: [0, 0, 0]}\n"
            f"initial: {{q: {q0}, v: [0, 0, 0], theta_hat: [{theta}], delta_hat: [0, 0, 0],"
            " xi: [0, 0, 0]}\n"
        )
        return run_simulation(scenario).summary

    free, held = run(False), run(True)
    assert free["status"] == held["status"] == "completed"
    assert free["joint_limits"]["j2"]["beyond"] > 0.05  # fell through its limit
    assert "not enforced" in free["joint_limit_warning"]
    assert held["joint_limits"]["j2"]["min_q"] > -2.0 - 1e-3  # held at it
    assert held["joint_limits"]["j2"]["first_t"] is not None
    assert held["joint_limit_warning"].startswith("joint limits reached (enforced by the plant)")
