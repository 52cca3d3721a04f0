"""robot.mass_scale: the URDF's masses and inertias scaled, for the plant and the model alike."""

from __future__ import annotations

import dataclasses as dc
from xml.etree import ElementTree

import numpy as np
import pytest
from conftest import (
    LONG_RUN_OVERRIDES,
    assert_one_line_error,
    assert_regressor_is_inverse_dynamics,
    satfault,
    scenario_path,
)
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from satfault_drake.robot import RobotModel, add_robot, urdf_content
from satfault_drake.scenario import MODELS_DIR, PACKAGE_PREFIX, RobotConfig, load_scenario

SCALE = 1.7
ARMS = [
    ("two_link.urdf", [0, 2], "analytic"),
    ("two_link.urdf", [0, 2], "from_urdf"),
    ("three_link_planar.urdf", [0, 2], "from_urdf"),
    ("touch.urdf", [0, 2, 1], "from_urdf"),
    ("touch.urdf", [0, 2, 1], "from_urdf_full"),
]


def _config(urdf: str, axes: list[int], regressor: str, scale: float = 1.0) -> RobotConfig:
    return RobotConfig(
        urdf=f"{PACKAGE_PREFIX}models/{urdf}",
        task_axes=axes,
        regressor=regressor,
        mass_scale=scale,
    )


@pytest.mark.parametrize(("urdf", "axes", "regressor"), ARMS)
def test_every_lumped_parameter_and_the_dynamics_scale_by_mass_scale(urdf, axes, regressor):
    base = RobotModel(_config(urdf, axes, regressor))
    scaled = RobotModel(_config(urdf, axes, regressor, SCALE))
    assert scaled.w == base.w
    np.testing.assert_allclose(scaled.theta_true, SCALE * base.theta_true, rtol=1e-12, atol=0)
    rng = np.random.default_rng(5)
    states = [tuple(rng.normal(size=base.n) for _ in range(3)) for _ in range(20)]
    for q, _, _ in states:
        np.testing.assert_allclose(
            scaled.mass_matrix(q), SCALE * base.mass_matrix(q), rtol=1e-12, atol=1e-15
        )
        np.testing.assert_allclose(
            scaled.gravity(q), SCALE * base.gravity(q), rtol=1e-12, atol=1e-15
        )
    # The scaled regressor and Θ against the scaled plant's own inverse dynamics.
    assert_regressor_is_inverse_dynamics(scaled, states)
    # Kinematics do not move.
    q = rng.normal(size=base.n)
    np.testing.assert_allclose(scaled.ee_position(q), base.ee_position(q), rtol=0, atol=1e-15)


def test_the_scaled_regressor_has_its_own_cache_entry():
    base = RobotModel(_config("touch.urdf", [0, 2, 1], "from_urdf"))
    scaled = RobotModel(_config("touch.urdf", [0, 2, 1], "from_urdf", SCALE))
    assert scaled.regressor.data.key != base.regressor.data.key
    np.testing.assert_allclose(scaled.theta_true, SCALE * base.theta_true, rtol=1e-12)
    again = RobotModel(_config("touch.urdf", [0, 2, 1], "from_urdf", SCALE))
    np.testing.assert_array_equal(again.theta_true, scaled.theta_true)


def test_a_scale_of_one_parses_the_file_itself():
    config = _config("touch.urdf", [0, 2, 1], "from_urdf")
    assert urdf_content(config) == (MODELS_DIR / "touch.urdf").read_bytes()


def test_relative_mesh_paths_still_resolve_when_scaled(tmp_path, monkeypatch):
    # A user's URDF with a mesh next to it: the scaled text is parsed from a string, so the
    # mesh's relative path must have been made absolute, wherever the process runs.
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "box.obj").write_text(
        "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
    )
    tree = ElementTree.parse(MODELS_DIR / "two_link.urdf")
    link = tree.getroot().find("link[inertial]")
    visual = ElementTree.SubElement(link, "visual")
    geometry = ElementTree.SubElement(visual, "geometry")
    ElementTree.SubElement(geometry, "mesh", filename="meshes/box.obj")
    urdf = tmp_path / "arm.urdf"
    tree.write(urdf)
    config = RobotConfig(urdf=str(urdf), mass_scale=2.0)
    text = urdf_content(config).decode()
    assert f'filename="{(tmp_path / "meshes" / "box.obj").resolve().as_uri()}"' in text
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_robot(plant, config)
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    assert inspector.num_geometries() >= 1
    unscaled = MultibodyPlant(0.0)
    add_robot(unscaled, dc.replace(config, mass_scale=1.0))
    unscaled.Finalize()
    for name in ("link1", "link2"):
        m2 = plant.GetBodyByName(name).default_mass()
        m1 = unscaled.GetBodyByName(name).default_mass()
        assert m2 == pytest.approx(2.0 * m1, rel=1e-14)


@pytest.mark.parametrize("value", ["0", "-1.5", ".nan", ".inf"])
def test_a_bad_mass_scale_is_refused_in_one_line(tmp_path, value):
    out = tmp_path / "run"
    proc = satfault(
        "run",
        scenario_path("fig3_proposed_sat_fault"),
        "--set",
        f"robot.mass_scale={value}",
        "--out",
        out,
    )
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, "robot.mass_scale", "positive number")
    assert not out.exists()


def test_the_mass_scale_reaches_the_simulated_plant():
    # The diagram's plant (not only the controller's model) carries the scaled masses.
    from satfault_drake.diagram import build_diagram

    scenario = load_scenario(scenario_path("touch_proposed_sat_fault"))
    heavy = dc.replace(scenario, robot=dc.replace(scenario.robot, mass_scale=2.5))
    masses = []
    for s in (scenario, heavy):
        plant = build_diagram(s).plant
        masses.append([plant.GetBodyByName(b).default_mass() for b in ("upper_arm", "forearm")])
    np.testing.assert_allclose(masses[1], 2.5 * np.array(masses[0]), rtol=1e-14)


def _touch(scale: float, overrides: dict | None = None):
    scenario = load_scenario(scenario_path("touch_proposed_sat_fault"), overrides=overrides)
    return dc.replace(scenario, robot=dc.replace(scenario.robot, mass_scale=scale))


def test_the_touch_gravity_margin_shrinks_linearly_and_fails_past_2_2_times():
    from satfault_drake.checks import assumption_warnings, gravity_margin

    u_max = np.array(_touch(1.0).actuator.u_max)
    peak = u_max - gravity_margin(_touch(1.0))
    np.testing.assert_allclose(u_max - gravity_margin(_touch(2.5)), 2.5 * peak, rtol=1e-9)
    # The shoulder's margin runs out first, at ū₂ / peak₂ times the estimated masses.
    limit = np.full(peak.shape, np.inf)
    limit[peak > 0] = u_max[peak > 0] / peak[peak > 0]  # the waist carries no gravity
    assert np.argmin(limit) == 1 and 2.1 < limit[1] < 2.3
    assert not any("Assumption 2" in w for w in assumption_warnings(_touch(2.0)))
    assert any("Assumption 2" in w and "joint 2" in w for w in assumption_warnings(_touch(2.5)))


@pytest.mark.parametrize("scale", [0.5, 2.0])
def test_the_touch_tracks_within_its_limits_from_half_to_twice_the_estimated_masses(scale):
    from satfault_drake.simulate import run_simulation

    run = run_simulation(_touch(scale, LONG_RUN_OVERRIDES))  # compiled where it can be
    log = run.log
    assert run.summary["status"] == "completed"
    e = np.linalg.norm(log["e"], axis=1)
    assert e[log["t"] >= log["t"][-1] - 5.0 - 1e-9].mean() < 1e-3
    assert np.all(np.abs(log["tau_applied"]) <= np.array([0.35, 0.15, 0.075]) + 1e-12)


def test_law_2_chatters_on_a_quarter_of_the_touchs_masses():
    # The light forearm under the 1 kHz hold: a period-2 cycle, the elbow torque flipping sign
    # at every sample and saturated most of the time (the paper's Fig. 6 chatter, README).
    from satfault_drake.simulate import run_simulation

    scenario = load_scenario(
        scenario_path("touch_law2_saturation"),
        overrides={
            "duration": 6.0,
            "log_period": 0.0005,
            "robot.mass_scale": 0.25,
            **LONG_RUN_OVERRIDES,  # compiled where it can be
        },
    )
    log = run_simulation(scenario).log
    late = log["t"] >= 4.0
    tau = log["tau_applied"][late, 2]
    flips_per_s = np.count_nonzero(np.diff(np.sign(tau))) / 2.0
    assert flips_per_s > 900
    assert np.mean(np.isclose(np.abs(tau), 0.075, rtol=0, atol=1e-9)) > 0.5
    # At the estimated masses the same law does not chatter.
    nominal = load_scenario(
        scenario_path("touch_law2_saturation"),
        overrides={"duration": 6.0, "log_period": 0.0005, **LONG_RUN_OVERRIDES},
    )
    log = run_simulation(nominal).log
    assert np.count_nonzero(np.diff(np.sign(log["tau_applied"][log["t"] >= 4.0, 2]))) < 10
