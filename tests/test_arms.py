"""The 6- and 7-joint arms: the Newton–Euler regressor, its base parameters, the URDF
conveniences (robot.base_link, robot.actuate, robot.package_paths, u_max from the URDF)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_one_line_error, assert_regressor_is_inverse_dynamics, satfault
from pydrake.multibody.tree import MultibodyForces

from satfault_drake import rnea_regressor as ne
from satfault_drake.checks import check_against_robot
from satfault_drake.robot import NewtonEulerRegressor, RobotModel, parameter_map
from satfault_drake.scenario import RobotConfig, Scenario, ScenarioError, load_scenario

MODELS = "package://satfault_drake/models"
ARM_CONFIGS = {
    "ur5e": dict(
        urdf=f"{MODELS}/ur5e.urdf",
        end_effector_frame="tool0",
        task_axes=[0, 1, 2],
        regressor="from_urdf",
        base_link="base_link",
        actuate="all_joints",
    ),
    "iiwa14": dict(
        urdf=f"{MODELS}/iiwa14.urdf",
        end_effector_frame="iiwa_link_ee",
        task_axes=[0, 1, 2],
        regressor="from_urdf",
        base_link="iiwa_link_0",
        actuate="all_joints",
    ),
}
SMALL = {
    "two_link": dict(urdf=f"{MODELS}/two_link.urdf", regressor="from_urdf"),
    "three_link_planar": dict(urdf=f"{MODELS}/three_link_planar.urdf", regressor="from_urdf"),
    "touch": dict(
        urdf=f"{MODELS}/touch.urdf",
        end_effector_frame="ee",
        task_axes=[0, 1, 2],
        regressor="from_urdf",
    ),
}


def _states(n: int, count: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    rng = np.random.default_rng(seed)
    return [
        (rng.uniform(-np.pi, np.pi, n), rng.normal(size=n), rng.normal(size=n), rng.normal(size=n))
        for _ in range(count)
    ]


@pytest.fixture(scope="module")
def arms() -> dict[str, RobotModel]:
    return {name: RobotModel(RobotConfig(**cfg)) for name, cfg in ARM_CONFIGS.items()}


def _newton_euler(robot: RobotModel) -> NewtonEulerRegressor:
    reg = robot.regressor
    return reg if isinstance(reg, NewtonEulerRegressor) else NewtonEulerRegressor(robot.plant)


def _every_arm(arms: dict[str, RobotModel]) -> list[tuple[str, RobotModel, NewtonEulerRegressor]]:
    out = []
    for name, cfg in SMALL.items():
        robot = RobotModel(RobotConfig(**cfg))
        out.append((name, robot, _newton_euler(robot)))
    for name, robot in arms.items():
        out.append((name, robot, _newton_euler(robot)))
    return out


def test_the_big_arms_use_the_newton_euler_regressor_and_the_small_ones_keep_theirs(arms):
    for robot in arms.values():
        assert isinstance(robot.regressor, NewtonEulerRegressor)
    for cfg in SMALL.values():
        assert not isinstance(RobotModel(RobotConfig(**cfg)).regressor, NewtonEulerRegressor)


def test_y_theta_is_the_plants_inverse_dynamics_at_100_states(arms):
    for name, robot, reg in _every_arm(arms):
        n = robot.n
        plant = robot.plant
        context, forces = plant.CreateDefaultContext(), MultibodyForces(plant)
        for q, v, _, a in _states(n, 100, 7):
            plant.SetPositions(context, q)
            plant.SetVelocities(context, v)
            forces.SetZero()
            plant.CalcForceElementsContribution(context, forces)  # gravity
            tau = plant.CalcInverseDynamics(context, a, forces)
            got = reg(q, v, v, a) @ reg.theta_true
            scale = np.abs(tau).max()
            assert np.abs(got - tau).max() <= 1e-9 * scale, name
        if reg is robot.regressor:  # the shared cross-check, through RobotModel.Y
            states = [(q, v, a) for q, v, _, a in _states(n, 20, 8)]
            assert_regressor_is_inverse_dynamics(robot, states)


def test_the_christoffel_form_with_b_unlike_v_and_the_skew_property(arms):
    for name, robot, reg in _every_arm(arms):
        n = robot.n
        th = reg.theta_true
        for q, v, b, a in _states(n, 20, 9):
            want = robot.mass_matrix(q) @ a + robot.coriolis_times(q, v, b) + robot.gravity(q)
            got = reg(q, v, b, a) @ th
            assert np.abs(got - want).max() <= 1e-9 * np.abs(want).max(), name
            # C(q, v) column by column from Y; Ṁ by central differences along v.
            zero = np.zeros(n)
            G = reg(q, zero, zero, zero) @ th
            C = np.column_stack([reg(q, v, e, zero) @ th - G for e in np.eye(n)])
            h = 1e-6
            Mdot = (robot.mass_matrix(q + h * v) - robot.mass_matrix(q - h * v)) / (2 * h)
            N = Mdot - 2 * C
            assert np.abs(N + N.T).max() <= 1e-6 * np.abs(Mdot).max() + 1e-9, name
            # and not trivially: C itself is not skew-free
            assert np.abs(C).max() > 1e-6, name


def test_the_base_set_is_the_numerical_rank_without_zero_or_duplicated_columns(arms):
    for name, robot, reg in _every_arm(arms):
        n = robot.n
        model = reg.model
        stack_full, stack_base = [], []
        for q, v, b, a in _states(n, 12 * n, 11):  # states the build did not use
            full = model.full(q, v, b, a, reg.gravity)
            stack_full.append(full)
            stack_base.append(full[:, reg.data.columns])
            # the dropped columns are exact combinations: Y_full π = Y Θ
            np.testing.assert_allclose(
                full @ model.pi,
                full[:, reg.data.columns] @ reg.theta_true,
                rtol=0,
                atol=1e-10 * (np.abs(full @ model.pi).max() + 1.0),
            )
        Wf, Wb = np.vstack(stack_full), np.vstack(stack_base)
        # structural zeros out, as the regressor does
        kept = np.abs(model.pi) > 0
        sv = np.linalg.svd(Wf[:, kept], compute_uv=False)
        rank = int(np.sum(sv > 1e-9 * sv[0]))
        assert reg.w == rank, (name, reg.w, rank)
        svb = np.linalg.svd(Wb, compute_uv=False)
        assert svb[-1] > 1e-7 * svb[0], name  # the base columns are independent
        norms = np.linalg.norm(Wb, axis=0)
        assert norms.min() > 1e-6 * norms.max(), name  # no zero column
        unit = Wb / norms
        cos = np.abs(unit.T @ unit) - np.eye(reg.w)
        assert cos.max() < 1 - 1e-6, name  # no duplicated (parallel) column


def test_the_base_set_is_the_first_independent_columns_whatever_the_rounding(arms):
    """The base columns are each the first, in body order, independent of the ones before it,
    and rounding noise far above a CPU's (1e-12 relative) does not change them: a scenario's
    Θ̂(0) names the same parameters on every machine (a pivoted QR's choice did not)."""
    rng = np.random.default_rng(5)
    for name, robot, reg in _every_arm(arms):
        model = reg.model
        # other states than the build's, the build's candidate columns (no structural zero, no
        # massless body)
        full = np.vstack([model.full(*s, reg.gravity) for s in _states(robot.n, 12 * robot.n, 3)])
        pi = model.pi.reshape(robot.n, 10)
        largest = np.abs(pi).max(axis=1, keepdims=True)
        candidate = (np.abs(pi) > ne.ZERO_TOL * largest) & (pi[:, :1] != 0.0)
        cols = np.flatnonzero(candidate.ravel())
        W = full[:, cols]
        base = ne.independent_columns(W, ne.RANK_TOL)
        assert np.array_equal(cols[base], reg.data.columns), name
        for _ in range(3):
            noisy = W * (1 + 1e-12 * rng.standard_normal(W.shape))
            assert np.array_equal(ne.independent_columns(noisy, ne.RANK_TOL), base), name
        # each dropped column is in the span of the kept columns before it
        for j in np.setdiff1d(np.arange(W.shape[1]), base):
            before = base[base < j]
            if before.size:
                fit = np.linalg.lstsq(W[:, before], W[:, j], rcond=None)[0]
                res = np.linalg.norm(W[:, before] @ fit - W[:, j])
            else:
                res = np.linalg.norm(W[:, j])
            assert res <= 1e-9 * np.linalg.norm(W, axis=0).max(), (name, j)


def test_independent_columns_keeps_the_first_of_equal_columns():
    a, b = np.array([1.0, 2.0, 3.0, 4.0]), np.array([0.0, 1.0, 0.0, -1.0])
    W = np.column_stack([a, b, a, 2 * a - b, np.zeros(4), a + 1e-3 * np.ones(4)])
    assert ne.independent_columns(W, 1e-9).tolist() == [0, 1, 5]


def test_the_small_arms_base_sets_match_the_symbolic_regressors():
    # Same span: Y_symbolic = Y_NE P, P square and invertible, at rounding level.
    for name, cfg in SMALL.items():
        robot = RobotModel(RobotConfig(**cfg))
        reg = _newton_euler(robot)
        assert reg.w == robot.w, name
        P, resid = parameter_map(reg, robot.regressor, robot.n)
        assert resid < 1e-10, name
        assert abs(np.linalg.det(P)) > 1e-8, name
        np.testing.assert_allclose(P @ robot.theta_true, reg.theta_true, rtol=1e-9, atol=1e-12)


def test_swapping_the_regressor_keeps_the_closed_loop_with_theta_hat_mapped():
    # The three-link scenario with the Newton–Euler regressor in place of the symbolic one,
    # Θ̂(0) mapped by P: the same YΘ̂, so the same closed loop (adaptation kept negligible,
    # Γ = 1e-12, since a diagonal Γ does not map to a diagonal P Γ Pᵀ).
    from satfault_drake.diagram import build_diagram
    from satfault_drake.simulate import run_simulation

    path = "diagrams/three_link_proposed_sat_fault.yaml"
    over = {"duration": 2.0, "backend": "python", "controller.gains.Gamma": [1e-12] * 6}
    scenario = load_scenario(path, overrides=over)
    base = run_simulation(scenario).log
    swapped_scenario = load_scenario(path, overrides=over)
    robot = RobotModel(swapped_scenario.robot)
    reg = NewtonEulerRegressor(robot.plant)
    P, resid = parameter_map(reg, robot.regressor, robot.n)
    assert resid < 1e-10
    robot.regressor, robot.theta_true = reg, reg.theta_true
    swapped_scenario.initial.theta_hat = list(P @ np.asarray(scenario.initial.theta_hat))
    built = build_diagram(swapped_scenario, robot=robot)
    swapped = run_simulation(swapped_scenario, built=built).log
    assert np.abs(swapped["q"] - base["q"]).max() < 1e-6


def test_build_and_evaluation_cost_grow_gently(arms):
    # A 7-joint arm builds in well under a second (the symbolic derivation took > 20 min).
    for robot in arms.values():
        assert robot.regressor.build_s < 5.0
    iiwa = arms["iiwa14"]
    assert iiwa.n == 7 and iiwa.w == 29 and arms["ur5e"].w == 30


# ---- conveniences ------------------------------------------------------------------------


def _refused(needle_field: str, **cfg) -> str:
    with pytest.raises(ScenarioError) as err:
        RobotModel(RobotConfig(**cfg))
    message = str(err.value)
    assert "\n" not in message and message.startswith(needle_field), message
    return message


def test_base_link_welds_a_free_root_and_is_refused_where_it_cannot_apply():
    cfg = dict(ARM_CONFIGS["ur5e"])
    # a URDF that needs it: without base_link the free root is refused, naming the remedy
    message = _refused("robot.urdf", **{**cfg, "base_link": ""})
    assert "robot.base_link" in message and "'base_link'" in message
    # with it, and with a pose: the end effector moves by the base's offset
    at_origin = RobotModel(RobotConfig(**cfg))
    moved = RobotModel(RobotConfig(**cfg, base_pose=[1.0, 2.0, 3.0]))
    q = np.array([0.1, -1.0, 1.2, -1.5, -1.5, 0.2])
    np.testing.assert_allclose(moved.ee_position(q) - at_origin.ee_position(q), [1, 2, 3])
    turned = RobotModel(RobotConfig(**cfg, base_pose=[0, 0, 0, 0, 0, np.pi]))
    x0, x1 = at_origin.ee_position(q), turned.ee_position(q)
    np.testing.assert_allclose(x1, [-x0[0], -x0[1], x0[2]], atol=1e-12)
    # a URDF that cannot use it: the two-link arm's root is welded by the URDF already
    message = _refused(
        "robot.base_link", urdf=f"{MODELS}/two_link.urdf", base_link="base", regressor="analytic"
    )
    assert "already attaches it" in message
    _refused("robot.base_link", **{**cfg, "base_link": "no_such_link"})
    _refused("robot.base_pose", **{**cfg, "base_pose": [1.0, 2.0]})
    _refused("robot.base_pose", **{**cfg, "base_link": "", "base_pose": [1.0, 2.0, 3.0]})


def test_actuate_all_joints_and_the_urdf_effort_limits():
    cfg = dict(ARM_CONFIGS["iiwa14"])
    message = _refused("robot.urdf", **{**cfg, "actuate": "transmissions"})
    assert "robot.actuate: all_joints" in message
    robot = RobotModel(RobotConfig(**cfg))
    assert robot.plant.num_actuators() == 7
    assert robot.effort_limits() == [320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0]
    ur5e = RobotModel(RobotConfig(**ARM_CONFIGS["ur5e"]))
    assert ur5e.effort_limits() == [150.0] * 3 + [28.0] * 3
    # the two-link URDF has its transmissions: all_joints cannot apply
    message = _refused(
        "robot.actuate", urdf=f"{MODELS}/two_link.urdf", actuate="all_joints", regressor="analytic"
    )
    assert "transmission" in message
    _refused("robot.actuate", **{**cfg, "actuate": "some"})


def _checked(scenario: Scenario) -> Scenario:
    """The scenario after its checks against the arm (which resolve u_max: [])."""
    check_against_robot(scenario, RobotModel(scenario.robot))
    return scenario


def test_u_max_empty_takes_the_urdf_limits_or_is_refused(tmp_path):
    scenario = _checked(
        load_scenario("diagrams/iiwa14_proposed_sat_fault.yaml", overrides={"actuator.u_max": []})
    )
    assert scenario.actuator.u_max == [320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0]
    with pytest.raises(ScenarioError, match=r"^actuator.u_max: \[\] is not allowed; joint"):
        _checked(
            load_scenario(
                "diagrams/three_link_proposed_sat_fault.yaml", overrides={"actuator.u_max": []}
            )
        )
    r = satfault(
        "run",
        "diagrams/three_link_proposed_sat_fault.yaml",
        "--set",
        "actuator.u_max=[]",
        "--out",
        tmp_path / "x",
    )
    assert r.returncode == 2
    assert_one_line_error(r.stderr, "actuator.u_max", "limit effort")
    assert not (tmp_path / "x").exists()


def _package(tmp_path, with_xml: bool = True):
    pkg = tmp_path / "my_arm_description"
    (pkg / "meshes").mkdir(parents=True)
    if with_xml:
        (pkg / "package.xml").write_text(
            '<?xml version="1.0"?><package format="2"><name>my_arm_description</name>'
            "<version>0.0.1</version><description>t</description>"
            '<maintainer email="a@b.c">a</maintainer><license>BSD</license></package>'
        )
    (pkg / "meshes" / "box.obj").write_text(
        "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
    )
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        '<?xml version="1.0"?><robot name="one">'
        '<link name="base"/><joint name="w" type="fixed"><parent link="world"/>'
        '<child link="base"/></joint>'
        '<link name="l1"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>'
        '<inertia ixx="1e-3" ixy="0" ixz="0" iyy="0.08" iyz="0" izz="0.08"/></inertial>'
        "<visual><geometry>"
        '<mesh filename="package://my_arm_description/meshes/box.obj"/>'
        "</geometry></visual></link>"
        '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>'
        '<axis xyz="0 -1 0"/><limit effort="10" lower="-3" upper="3" velocity="5"/></joint>'
        '<link name="ee"/><joint name="e" type="fixed"><parent link="l1"/><child link="ee"/>'
        '<origin xyz="1 0 0"/></joint></robot>'
    )
    return pkg, urdf


def test_package_paths_resolve_a_users_package_and_refuse_a_folder_that_is_not_one(tmp_path):
    pkg, urdf = _package(tmp_path)
    cfg = dict(
        urdf=str(urdf),
        end_effector_frame="ee",
        task_axes=[0],
        regressor="from_urdf",
        actuate="all_joints",
    )
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from satfault_drake.robot import add_robot

    def with_geometry(config: RobotConfig) -> int:  # as the diagram and the animation parse it
        plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), time_step=0.0)
        add_robot(plant, config)
        plant.Finalize()
        return len(plant.GetVisualGeometriesForBody(plant.GetBodyByName("l1")))

    with pytest.raises(ScenarioError) as err:  # the mesh's package is unknown without it
        with_geometry(RobotConfig(**cfg))
    assert str(err.value).startswith("robot.urdf: ") and "my_arm_description" in str(err.value)
    assert with_geometry(RobotConfig(**cfg, package_paths=[str(pkg)])) == 1
    robot = RobotModel(RobotConfig(**cfg, package_paths=[str(pkg)]))
    assert robot.n == 1 and robot.effort_limits() == [10.0]
    plain = tmp_path / "plain"
    plain.mkdir()
    message = _refused("robot.package_paths", **cfg, package_paths=[str(plain)])
    assert "package.xml" in message
    _refused("robot.package_paths", **cfg, package_paths=[str(tmp_path / "missing")])
    # a scenario's relative package path is relative to the scenario file
    scenario_file = tmp_path / "s.yaml"
    scenario_file.write_text(
        "robot: {urdf: arm.urdf, end_effector_frame: ee, task_axes: [0], regressor: from_urdf,"
        " actuate: all_joints, package_paths: [my_arm_description]}\n"
        "trajectory: {center: [0.5], rate: [0.0], amplitude: [0.1], frequency: [0.5],"
        " phase: [0.0]}\n"
        "controller: {gains: {K_s: [2.0], K_J: [2.0], K_P: [1.0], K_xi: [3.0], lam: [5.0],"
        " Gamma: [1.0, 1.0], Gamma_delta: [1.0]}}\n"
        "actuator: {u_max: [], delta: [0.0]}\n"
        "initial: {q: [0.5], v: [0.0], theta_hat: [0.1, 0.1], delta_hat: [0.0], xi: [0.0]}\n"
    )
    loaded = _checked(load_scenario(scenario_file))
    assert loaded.robot.package_paths == [str(pkg.resolve())]
    assert loaded.actuator.u_max == [10.0]


def test_newton_euler_refuses_a_free_body_in_one_line():
    from pydrake.multibody.plant import MultibodyPlant

    from satfault_drake.robot import add_robot

    plant = MultibodyPlant(0.0)
    add_robot(plant, RobotConfig(urdf=f"{MODELS}/ur5e.urdf"))
    plant.Finalize()
    with pytest.raises(ne.NewtonEulerError, match="robot.base_link"):
        ne.NewtonEulerModel(plant)


def test_the_newton_euler_kinematics_are_the_plants_with_a_turned_and_tilted_base():
    rng = np.random.default_rng(5)
    for pose in ([], [0.3, -0.2, 0.5, 0.1, 0.2, 0.3]):
        cfg = {**ARM_CONFIGS["ur5e"], "base_pose": pose}
        robot = RobotModel(RobotConfig(**cfg))  # base_link_inertia is turned by π in the URDF
        model, body, point = robot._fast
        reg = robot.regressor
        plant = robot.plant
        context, forces = plant.CreateDefaultContext(), MultibodyForces(plant)
        for _ in range(10):
            q, v, a = rng.normal(size=(3, 6))
            x, J, Jd = model.kinematics(q, v, body, point)
            np.testing.assert_allclose(x, robot.ee_position(q), rtol=0, atol=1e-12)
            np.testing.assert_allclose(J, robot.jacobian(q), rtol=0, atol=1e-12)
            np.testing.assert_allclose(Jd, robot.jdot(q, v), rtol=0, atol=1e-11)
            plant.SetPositions(context, q)
            plant.SetVelocities(context, v)
            forces.SetZero()
            plant.CalcForceElementsContribution(context, forces)
            tau = plant.CalcInverseDynamics(context, a, forces)
            got = reg(q, v, v, a) @ reg.theta_true
            assert np.abs(got - tau).max() <= 1e-9 * np.abs(tau).max()


@pytest.mark.parametrize("name", ["ur5e_proposed_sat_fault", "iiwa14_proposed_sat_fault"])
def test_the_arms_run_on_the_composed_cpp_blocks_and_compiled_is_one_choice_away(name):
    """The default is the composed diagram (symbolic), every block its own system; --set and a
    sweep's set: choose the compiled backend."""
    from satfault_drake.sweep.config import load_sweep

    assert load_scenario(f"diagrams/{name}.yaml").backend == "symbolic"
    over = load_scenario(f"diagrams/{name}.yaml", overrides={"backend": "compiled"})
    assert over.backend == "compiled"
    sweep = load_sweep(
        data=f"name: s\nscenarios: [{name}.yaml]\nset: [backend=compiled, duration=1]\n"
        "axes: [{field: actuator.fault_onset, values: [0.5]}]\n"
    )
    assert [s.backend for s in sweep.scenarios] == ["compiled"]
