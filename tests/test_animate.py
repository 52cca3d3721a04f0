"""`satfault animate`: the Meshcat replay of a run as a standalone page, drawn by Chromium.

The run is the paper's proposed scenario cut to 2 s (it saturates at the start, then tracks).
The page is opened in headless Chromium with no GPU and no name resolution (it must draw from
its own contents, offline) and paused at chosen times of the animation; the screenshots are
read back as pixels. Chromium is required: .ci/test (the test command) installs Debian's `chromium`.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_one_line_error, satfault, scenario_path
from matplotlib.image import imread

from satfault_drake import load_log, load_scenario
from satfault_drake.animate import (
    CHROMIUM_NAMES,
    AnimationError,
    animation_html,
    saturation_colour,
    saturation_ratio,
    screenshot,
    show_animation,
)

SCENARIO = "fig3_proposed_sat_fault"
EARLY, LATE = 0.0, 1.9  # [s] two times of the 2 s run's animation


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("animate") / "run"
    result = satfault(
        "run", scenario_path(SCENARIO), "--set", "duration=2", "--out", out, "--quiet"
    )
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def page(run_dir) -> Path:
    result = satfault("animate", run_dir)
    assert result.returncode == 0, result.stderr
    out = run_dir / "animation.html"
    assert result.stdout.strip() == str(out)
    return out


# --------------------------------------------------------------------------------------------
# The saturation colouring


def test_saturation_ratio_is_the_actuator_input_over_its_limit():
    scenario = load_scenario(
        scenario_path(SCENARIO),
        overrides={"actuator.u_max": [25.0, float("inf")], "actuator.fault_onset": 1.0},
    )  # δ = [0.2, 0.3] from t = 1 s on
    log = {"t": np.array([0.0, 0.5, 1.0, 1.5]), "tau_cmd": np.array([[30.0, 10.0]] * 4)}
    log["tau_cmd"][3] = [-12.5, -1e6]
    ratio = saturation_ratio(log, scenario)
    # Before the onset 30/25; from it on (1 − 0.2)·30/25; ū = ∞ never saturates.
    np.testing.assert_allclose(ratio, [[1.2, 0.0], [1.2, 0.0], [0.96, 0.0], [0.4, 0.0]])


def test_saturation_colour_runs_from_green_through_yellow_to_red():
    green, yellow, red = saturation_colour(0.0), saturation_colour(0.5), saturation_colour(1.0)
    assert green[1] > 0.6 > max(green[0], green[2])
    assert min(yellow[0], yellow[1]) > 0.7 > yellow[2]
    assert red[0] > 0.8 > 0.2 > max(red[1], red[2])
    assert saturation_colour(3.0) == red  # beyond the limit: still saturated
    assert saturation_colour(float("nan")) == red
    quarter = saturation_colour(0.25)
    assert green[0] < quarter[0] < yellow[0]


# --------------------------------------------------------------------------------------------
# The command and the page


def test_animate_writes_a_page_that_needs_no_network(page, run_dir):
    text = page.read_text(encoding="utf-8")
    assert text.lstrip().lower().startswith(("<!doctype html", "<html"))
    assert "satfault-legend" in text and SCENARIO in text
    # Nothing the page loads comes from the network: no remote script, style, image or fetch.
    # (The WebXR button's link to immersiveweb.dev is a hyperlink, not something loaded.)
    tags = r"""<(?:script|link|img|iframe|source|embed|object)\b[^>]*\b(?:src|href|data)\s*=\s*"""
    remote_url = r"""["']?\s*(?:https?:)?//"""
    assert re.findall(tags + remote_url, text, re.IGNORECASE) == []
    assert re.findall(r"""(?:fetch|import)\(\s*["'`](?:https?:)?//""", text) == []
    assert re.findall(r"""(?:@import\s+|url\()\s*["']?(?:https?:)?//""", text) == []
    assert len(text) > 100_000  # three.js and the recording are inlined
    # Nothing else was written beside it.
    assert sorted(p.name for p in run_dir.iterdir()) == [
        "animation.html",
        "log.npz",
        "scenario.yaml",
        "summary.json",
    ]


def test_animate_refuses_to_overwrite_without_force(page, run_dir, tmp_path):
    before = page.read_bytes()
    result = satfault("animate", run_dir)
    assert result.returncode == 2
    assert_one_line_error(result.stderr, str(page), "--force")
    assert page.read_bytes() == before
    out = tmp_path / "sub" / "replay.html"
    out.parent.mkdir()
    out.write_text("mine")
    assert satfault("animate", run_dir, "--out", out).returncode == 2
    assert out.read_text() == "mine"
    result = satfault("animate", run_dir, "--out", out, "--force")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(out)
    assert "satfault-legend" in out.read_text(encoding="utf-8")
    assert sorted(p.name for p in out.parent.iterdir()) == ["replay.html"]  # no temporary file


def test_animate_bad_input_is_one_line_and_writes_nothing(run_dir, tmp_path):
    not_a_run = tmp_path / "empty"
    not_a_run.mkdir()
    half = tmp_path / "half"
    half.mkdir()
    shutil.copy(run_dir / "log.npz", half / "log.npz")
    broken = tmp_path / "broken"
    broken.mkdir()
    shutil.copy(run_dir / "scenario.yaml", broken / "scenario.yaml")
    (broken / "log.npz").write_text("not an npz")
    cases = {
        tmp_path / "missing": "no such run folder",
        not_a_run: "no log.npz",
        half: "no scenario.yaml",
        broken: "not a readable log",
        run_dir / "log.npz": "not a folder",
    }
    for folder, needle in cases.items():
        result = satfault("animate", folder)
        assert result.returncode == 2, (folder, result.stderr)
        assert_one_line_error(result.stderr, needle)
        assert result.stdout == ""
    for folder in (not_a_run, half, broken):
        assert not (folder / "animation.html").exists()
    result = satfault("animate", run_dir, "--out", tmp_path / "replay.png")
    assert result.returncode == 2
    assert_one_line_error(result.stderr, "expected a file name ending in .html")
    result = satfault("animate", run_dir, "--out", tmp_path, "--force")
    assert result.returncode == 2
    assert_one_line_error(result.stderr, "expected a file name ending in .html")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken", "empty", "half"]


def test_a_diverged_log_is_animated_up_to_its_last_finite_sample(run_dir):
    log = load_log(run_dir)
    scenario = load_scenario(run_dir / "scenario.yaml")
    log["q"][150:] = np.nan
    assert "satfault-legend" in animation_html(log, scenario)
    log["q"][:] = np.nan
    with pytest.raises(AnimationError, match="no finite q"):
        animation_html(log, scenario)
    del log["x_d"]
    with pytest.raises(AnimationError, match="missing signal"):
        animation_html(log, scenario)


def test_show_animation_embeds_the_page_for_a_notebook(run_dir):
    view = show_animation(run_dir, height=300)
    text = view.data
    assert text.startswith("<div><iframe srcdoc=") and "height: 300px" in text
    assert "satfault-legend" in text and "<script" not in text  # the page is escaped in srcdoc
    log, scenario = load_log(run_dir), load_scenario(run_dir / "scenario.yaml")
    assert "satfault-legend" in show_animation((log, scenario)).data


# --------------------------------------------------------------------------------------------
# Drawn by Chromium


def _chromium_or_fail() -> None:
    if not any(shutil.which(name) for name in CHROMIUM_NAMES):
        pytest.fail(
            "chromium is not installed: this test renders the animation page in headless "
            "Chromium (apt-get install chromium; .ci/test installs it)"
        )


# The legend's colour bar holds the joint colours too: it is left out of the pictures.
NO_LEGEND = "<style>#satfault-legend { display: none; }</style>"
HIDE_ARM = """<script>
(function hide() {
  if (viewer.animator.actions.length) { viewer.set_property(["drake", "arm"], "visible", false); }
  else { setTimeout(hide, 20); }
})();
</script>"""


def _variant(page: Path, out: Path, *fragments: str) -> Path:
    """The page with fragments added at the end of its body."""
    text = page.read_text(encoding="utf-8")
    end = text.rfind("</body>")
    out.write_text(text[:end] + "".join(fragments) + text[end:], encoding="utf-8")
    return out


def _rgb(png: Path) -> np.ndarray:
    image = imread(png)
    assert image.ndim == 3 and image.shape[2] in (3, 4)
    return image[:, :, :3].astype(float)


def _count(image: np.ndarray, colour: list[float], tol: float = 0.2) -> int:
    """Pixels near a hue: within tol of the colour after scaling both to unit brightness."""
    norm = image / np.maximum(image.max(axis=2, keepdims=True), 1e-6)
    ref = np.asarray(colour) / max(colour)
    return int(np.sum(np.all(np.abs(norm - ref) < tol, axis=2) & (image.max(axis=2) > 0.3)))


def test_chromium_draws_the_arm_and_it_moves(page, run_dir, tmp_path):
    _chromium_or_fail()
    shown = _variant(page, tmp_path / "shown.html", NO_LEGEND)
    bare = _variant(page, tmp_path / "bare.html", NO_LEGEND, HIDE_ARM)
    early = _rgb(screenshot(shown, tmp_path / "early.png", EARLY))
    late = _rgb(screenshot(shown, tmp_path / "late.png", LATE))
    bare = _rgb(screenshot(bare, tmp_path / "bare.png", LATE))

    # Not blank: the picture has structure, not one flat colour.
    for image in (early, late):
        assert image.std() > 0.05
        assert len(np.unique(image.reshape(-1, 3).round(2), axis=0)) > 100
    # The arm is drawn: hiding its URDF geometry changes many pixels, the blue of link 1 among
    # them (two_link.urdf: rgba 0.2 0.4 0.8).
    arm_pixels = np.any(np.abs(late - bare) > 0.1, axis=2).sum()
    assert arm_pixels > 2000, arm_pixels
    link1 = [0.2, 0.4, 0.8]
    assert _count(late, link1) > 1000 > 50 > _count(bare, link1)
    # It moves: the two times of the animation differ.
    moved = np.any(np.abs(early - late) > 0.1, axis=2).sum()
    assert moved > 1000, moved

    # The joints' colours follow the saturation ratio of the log at those times.
    log = load_log(run_dir)
    ratio = saturation_ratio(log, load_scenario(run_dir / "scenario.yaml"))
    k_early, k_late = (int(np.argmin(np.abs(log["t"] - t))) for t in (EARLY, LATE))
    assert ratio[k_early].min() >= 1.0  # both actuators saturate at the start: red joints
    # At the end joint 2 carries almost nothing (green) and joint 1 holds the arm against
    # gravity inside its limit (orange, not red).
    assert ratio[k_late, 1] < 0.05 and ratio[k_late, 0] < 0.8
    red, green = saturation_colour(1.0), saturation_colour(0.0)
    assert _count(early, red) > 150 > 30 > _count(early, green)
    assert _count(late, green) > 150 > 30 > _count(late, red)


def test_the_meshcat_is_gone_before_another_thread_collects_garbage(run_dir):
    # Drake aborts the process when a Meshcat is destroyed on another thread than the one that
    # made it, as a Jupyter kernel's garbage collector can do: animation_html destroys its own.
    code = f"""
import gc, sys, threading
from satfault_drake.animate import animation_html
from satfault_drake.simulate import load_run
gc.disable()
run = load_run({str(run_dir)!r}); log, scenario = run.log, run.scenario
pages = []
worker = threading.Thread(target=lambda: pages.append(animation_html(log, scenario)))
worker.start()
worker.join()
gc.collect()
print(len(pages[0]) > 100_000)
"""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "True"


def test_the_camera_frames_every_body_of_a_7_joint_arm_its_base_included():
    # Independently of _camera's formula: the angle from the camera's axis to each body's
    # origin stays within half the vertical field of view.
    from satfault_drake.animate import CAMERA_FOV, _camera, _view_direction, body_points
    from satfault_drake.robot import RobotModel
    from satfault_drake.scenario import load_scenario

    scenario = load_scenario("iiwa14_proposed_sat_fault")
    robot = RobotModel(scenario.robot)
    q = np.array([scenario.initial.q, np.zeros(robot.n)])
    points = body_points(robot.plant, robot.plant.CreateDefaultContext(), q)
    assert points.shape[1] >= 2 * (robot.n + 1)  # every link at both configurations
    assert np.any(np.linalg.norm(points, axis=0) < 1e-9)  # the base, at the world's origin
    camera, target = _camera(points, _view_direction(scenario.robot.task_axes))
    axis = (target - camera) / np.linalg.norm(target - camera)
    rays = points - camera[:, None]
    angles = np.degrees(np.arccos(axis @ rays / np.linalg.norm(rays, axis=0)))
    assert angles.max() < 0.8 * CAMERA_FOV / 2
