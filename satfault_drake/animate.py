"""Replays a logged run in Meshcat and exports it as a standalone HTML page.

The arm is drawn from its URDF's visual geometry by Drake's ``MeshcatVisualizer``: a plant and
its SceneGraph are built from the run's scenario, the logged q is set in the plant's context at
the recorded times and published into a Meshcat recording. On top of the arm:

* the desired path X^d as a line (its untracked world coordinates taken from the arm's end
  effector), and the current X^d(t) as a small sphere;
* the actual end-effector path, traced as the arm moves (pieces of line made visible in turn);
* a sphere at each actuated joint, coloured by how far into saturation its actuator is: the
  ratio |(1 − δ(t)) τᵖ| / ū of the actuator's input (3)-(4) to its limit, green at 0, yellow at
  1/2, red at 1 and beyond (saturated); ū = ∞ gives 0. In the sampled time model the logged τᵖ is
  the controller's output at the log's sample times (before the zero-order hold).

``Meshcat.StaticHtml()`` then gives a self-contained page (three.js and the recording inlined)
that opens offline and plays the run in real time, looping. ``animate_run`` writes it for a run
folder (``satfault animate``), ``show_animation`` shows it inline in a notebook, and
``screenshot`` renders one instant of a page with headless Chromium.
"""

from __future__ import annotations

import gc
import html
import logging
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from satfault_drake.files import BadInput, write_atomic

if TYPE_CHECKING:
    from satfault_drake.scenario import Scenario

# Frames per second of the recording (the log is sampled at 100 Hz; 30 frames a second play it
# smoothly and keep a 30 s run's page small).
FPS = 30.0
# The signals of the log an animation reads.
ANIMATED_SIGNALS = ("t", "q", "x_d", "tau_cmd")
# Colours (RGB in [0, 1]).
DESIRED_RGBA = (0.55, 0.2, 0.75, 1.0)
ACTUAL_RGBA = (0.1, 0.1, 0.1, 1.0)
TARGET_RGBA = (0.55, 0.2, 0.75, 0.8)
_RATIO_STOPS = np.array([0.0, 0.5, 1.0])
_RATIO_COLOURS = np.array([[0.1, 0.75, 0.2], [0.95, 0.8, 0.1], [0.9, 0.1, 0.1]])
CHROMIUM_NAMES = ("chromium", "chromium-browser")
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",  # WebGL then runs on Chromium's software renderer (SwiftShader)
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    # No name resolves: the page has to render from its own contents.
    "--host-resolver-rules=MAP * ~NOTFOUND",
)


class AnimationError(BadInput):
    """Bad input to an animation (a run folder that is not one, a bad output name): one line."""


def saturation_ratio(log: dict[str, np.ndarray], scenario: Scenario) -> np.ndarray:
    """|(1 − δ(t)) τᵖ| / ū per sample and joint (N, n): ≥ 1 where the actuator saturates.

    δ(t) is the scenario's δ from its fault onset on and 0 before it, as in the actuator block.
    """
    a = scenario.actuator
    t = np.asarray(log["t"], dtype=float)
    tau = np.asarray(log["tau_cmd"], dtype=float)
    delta = np.where((t >= a.fault_onset)[:, None], np.asarray(a.delta, dtype=float), 0.0)
    u_max = np.asarray(a.u_max, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.abs((1.0 - delta) * tau) / u_max
    return np.where(np.isinf(u_max), 0.0, ratio)


def saturation_colour(ratio: float) -> list[float]:
    """The joint colour of a saturation ratio: green at 0, yellow at 1/2, red from 1 on."""
    r = float(np.clip(ratio, 0.0, 1.0)) if np.isfinite(ratio) else 1.0
    return [float(np.interp(r, _RATIO_STOPS, _RATIO_COLOURS[:, k])) for k in range(3)]


def _check_log(log: dict[str, np.ndarray], n: int, p: int) -> np.ndarray:
    """The rows of the log to animate (those with a finite q); raises AnimationError."""
    missing = [k for k in ANIMATED_SIGNALS if k not in log]
    if missing:
        raise AnimationError(f"log: missing signal(s) {', '.join(missing)}")
    t = np.asarray(log["t"])
    shapes = {"q": (t.size, n), "tau_cmd": (t.size, n), "x_d": (t.size, p)}
    for name, shape in shapes.items():
        if np.shape(log[name]) != shape:
            raise AnimationError(
                f"log: {name} has shape {np.shape(log[name])}, expected {shape} for this "
                "scenario's arm"
            )
    if t.ndim != 1 or t.size == 0:
        raise AnimationError("log: no samples to animate")
    finite = np.all(np.isfinite(log["q"]), axis=1) & np.isfinite(t)
    if not finite[0]:
        raise AnimationError("log: its first sample has no finite q")
    # A run that diverged ends in non-finite states: animate the part before.
    return np.arange(finite.size if finite.all() else int(np.argmin(finite)))


def _frames(t: np.ndarray, fps: float) -> list[tuple[int, int]]:
    """(frame number, log row) pairs: frame j shows the sample nearest to t[0] + j/fps."""
    count = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    wanted = t[0] + np.arange(count) / fps
    rows = np.clip(np.searchsorted(t, wanted), 0, t.size - 1)
    before = np.clip(rows - 1, 0, t.size - 1)
    nearer = np.abs(t[before] - wanted) < np.abs(t[rows] - wanted)
    rows = np.where(nearer, before, rows)
    return list(zip(range(count), rows.tolist(), strict=True))


# The camera's vertical field of view [degrees]: narrower than Meshcat's 75° default, so the arm
# is seen with little perspective distortion.
CAMERA_FOV = 40.0


def _view_direction(task_axes: list[int]) -> np.ndarray:
    """Unit vector from the scene to the camera: facing a vertical task plane, else oblique."""
    if len(task_axes) == 2 and 2 in task_axes:
        normal = np.zeros(3)
        normal[3 - sum(task_axes)] = 1.0  # the world axis not in the task plane
        direction = -normal + np.array([0.0, 0.0, 0.1])
    elif len(task_axes) == 2:  # a horizontal task plane: look down on it at a slant
        direction = np.array([0.0, -0.5, 1.0])
    else:
        direction = np.array([-1.0, -1.4, 0.8])
    return direction / np.linalg.norm(direction)


# The camera's distance leaves this factor of the scene's bounding sphere in view (the links'
# meshes reach past their frames' origins).
CAMERA_MARGIN = 1.3


def _camera(points: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A camera position and target that frame ``points`` (3, N) seen from ``direction``:
    the sphere around their bounding box, CAMERA_MARGIN times larger, fills the field of view."""
    lo, hi = points.min(axis=1), points.max(axis=1)
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.1)
    distance = CAMERA_MARGIN * radius / np.sin(np.radians(CAMERA_FOV / 2))
    return centre + distance * direction, centre


def body_points(plant: object, context: object, q: np.ndarray) -> np.ndarray:
    """Every body's origin in the world (3, N), the base and the welded links among them, at
    the first, middle and last logged configurations: what the camera must keep in view."""
    from pydrake.multibody.tree import BodyIndex

    out = []
    for k in sorted({0, len(q) // 2, len(q) - 1}):
        plant.SetPositions(context, q[k])  # type: ignore[attr-defined]
        for i in range(plant.num_bodies()):  # type: ignore[attr-defined]
            body = plant.get_body(BodyIndex(i))  # type: ignore[attr-defined]
            out.append(body.EvalPoseInWorld(context).translation())
    return np.array(out).T


def _overlay(scenario: Scenario, joint_names: list[str]) -> str:
    """A legend and a clock drawn over the Meshcat pane."""
    joints = ", ".join(html.escape(name) for name in joint_names)
    stops = ", ".join(
        f"rgb({', '.join(str(round(255 * c)) for c in saturation_colour(r))}) {100 * r:.0f}%"
        for r in (0.0, 0.5, 1.0)
    )
    g, k = DESIRED_RGBA, ACTUAL_RGBA

    def css(c: tuple[float, ...]) -> str:
        return f"rgb({round(255 * c[0])}, {round(255 * c[1])}, {round(255 * c[2])})"

    return f"""
<div id="satfault-legend" style="position: fixed; left: 10px; bottom: 10px; padding: 6px 10px;
  background: rgba(255, 255, 255, 0.85); font: 13px sans-serif; border-radius: 4px;">
  <b>{html.escape(scenario.name)}</b> &nbsp; <span id="satfault-clock">t = 0.00 s</span><br>
  <span style="color: {css(g)}">&#9473;&#9473;</span> desired path X<sup>d</sup>
  (sphere: X<sup>d</sup>(t))
  &nbsp; <span style="color: {css(k)}">&#9473;&#9473;</span> actual path<br>
  joints ({joints}): |(1 &minus; &delta;) &tau;<sup>p</sup>| / &#363; &nbsp; 0
  <span style="display: inline-block; width: 90px; height: 10px;
    background: linear-gradient(to right, {stops});"></span> 1 (saturated)
</div>
<script>
setInterval(function () {{
  var a = viewer.animator.actions;
  if (a.length) {{
    document.getElementById("satfault-clock").textContent = "t = " + a[0].time.toFixed(2) + " s";
  }}
}}, 100);
</script>
"""


def _insert_before_body_end(page: str, fragment: str) -> str:
    end = page.rfind("</body>")
    return page + fragment if end < 0 else page[:end] + fragment + page[end:]


def animation_html(log: dict[str, np.ndarray], scenario: Scenario, *, fps: float = FPS) -> str:
    """The standalone HTML page of the run's animation (see the module docstring)."""
    try:
        return _animation_html(log, scenario, fps)
    finally:
        # The diagram and its Meshcat form a reference cycle; a Meshcat must be destroyed on
        # the thread that made it (a Jupyter kernel's garbage collector may run on another and
        # Drake then aborts), so collect it here.
        gc.collect()


def _animation_html(log: dict[str, np.ndarray], scenario: Scenario, fps: float) -> str:
    from pydrake.geometry import (
        Meshcat,
        MeshcatParams,
        MeshcatVisualizer,
        MeshcatVisualizerParams,
        Rgba,
        Role,
        Sphere,
    )
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from satfault_drake.robot import add_robot

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    add_robot(plant, scenario.robot)
    plant.Finalize()
    n = plant.num_velocities()
    axes = list(scenario.robot.task_axes)
    rows = _check_log(log, n, len(axes))
    if plant.num_positions() != n:
        raise AnimationError("robot.urdf: only joints with as many positions as velocities")
    if not plant.HasFrameNamed(scenario.robot.end_effector_frame):
        raise AnimationError(
            f"robot.end_effector_frame: {scenario.robot.end_effector_frame!r}: no such frame"
        )
    ee = plant.GetFrameByName(scenario.robot.end_effector_frame)
    # The joint of each velocity index: the actuator that τᵖ[i] drives.
    joints = [None] * n
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_velocities() == 1:
            joints[joint.velocity_start()] = joint
    if any(j is None for j in joints):
        raise AnimationError("robot.urdf: only one-degree-of-freedom joints can be animated")

    # Meshcat serves on a local port while the scene is built; its "listening" line is noise.
    drake_logger = logging.getLogger("drake")
    level = drake_logger.level
    drake_logger.setLevel(logging.WARNING)
    try:
        meshcat = Meshcat(MeshcatParams(host="localhost"))
    finally:
        drake_logger.setLevel(level)
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder,
        scene_graph,
        meshcat,
        MeshcatVisualizerParams(role=Role.kIllustration, prefix="arm", publish_period=1.0 / fps),
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)

    t = np.asarray(log["t"], dtype=float)[rows]
    q = np.asarray(log["q"], dtype=float)[rows]
    x_d = np.asarray(log["x_d"], dtype=float)[rows]
    ratio = saturation_ratio(log, scenario)[rows]
    start = t[0]

    # Kinematics of every logged sample: the end effector and the joints in the world.
    ee_path = np.empty((3, t.size))
    joint_path = np.empty((n, 3, t.size))
    for k in range(t.size):
        plant.SetPositions(plant_context, q[k])
        ee_path[:, k] = ee.CalcPoseInWorld(plant_context).translation()
        for i, joint in enumerate(joints):
            joint_path[i, :, k] = (
                joint.frame_on_child().CalcPoseInWorld(plant_context).translation()
            )
    desired = ee_path.copy()
    desired[axes, :] = x_d.T
    # The joint spheres scale with the arm's length (joint to joint to the end effector).
    chain = np.vstack([joint_path[:, :, 0], ee_path[:, 0]])
    length = float(np.sum(np.linalg.norm(np.diff(chain, axis=0), axis=1)))
    radius = max(0.04 * length, 0.01)

    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    view = _view_direction(axes)
    size = float(np.linalg.norm(np.ptp(np.hstack([ee_path, desired, *joint_path]), axis=1)))
    trace = ee_path + (2e-3 * size) * view[:, None]
    meshcat.SetLine("run/desired", desired, line_width=2.0, rgba=Rgba(*DESIRED_RGBA))
    meshcat.SetObject("run/target", Sphere(0.5 * radius), Rgba(*TARGET_RGBA))
    for joint in joints:
        meshcat.SetObject(f"run/joints/{joint.name()}", Sphere(radius), Rgba(0.5, 0.5, 0.5, 1.0))
    # The traced path is drawn a hair in front of the desired one (towards the camera), so the
    # two do not fight where the arm tracks, in pieces of about 1/150 of the run (at least one
    # frame), each shown from the time its last sample is reached.
    piece = max(1.0 / fps, (t[-1] - start) / 150.0)
    bounds = np.unique(
        np.searchsorted(t, start + piece * np.arange(1, int((t[-1] - start) / piece) + 2))
    )
    pieces = []
    first = 0
    for last in np.clip(bounds, 1, t.size - 1):
        if last > first:
            path = f"run/trace/{len(pieces)}"
            meshcat.SetLine(
                path, trace[:, first : last + 1], line_width=3.0, rgba=Rgba(*ACTUAL_RGBA)
            )
            pieces.append((path, t[last]))
            first = last

    visualizer.StartRecording(set_transforms_while_recording=False)
    shown: set[str] = set()  # the pieces of the trace made visible so far
    for frame, k in _frames(t, fps):
        # The middle of the frame's interval maps to exactly this frame number.
        when = start + (frame + 0.5) / fps
        context.SetTime(when)
        plant.SetPositions(plant_context, q[k])
        diagram.ForcedPublish(context)
        meshcat.SetTransform("run/target", RigidTransform(desired[:, k]), when)
        for i, joint in enumerate(joints):
            name = f"run/joints/{joint.name()}"
            meshcat.SetTransform(name, RigidTransform(joint_path[i, :, k]), when)
            meshcat.SetProperty(
                f"{name}/<object>", "material.color", saturation_colour(ratio[k, i]), when
            )
        for path, shown_from in pieces:
            if frame == 0 or (path not in shown and t[k] >= shown_from):
                meshcat.SetProperty(path, "visible", bool(t[k] >= shown_from), when)
                if t[k] >= shown_from:
                    shown.add(path)
    visualizer.PublishRecording()

    meshcat.SetCamera(Meshcat.PerspectiveCamera(fov=CAMERA_FOV, near=0.01, far=1000.0))
    scene = np.hstack([ee_path, desired, *joint_path, body_points(plant, plant_context, q)])
    camera, target = _camera(scene, view)
    meshcat.SetCameraPose(camera, target)
    page = meshcat.StaticHtml()
    return _insert_before_body_end(page, _overlay(scenario, [j.name() for j in joints]))


def _read_run(run_dir: str | Path) -> tuple[dict[str, np.ndarray], Scenario]:
    from satfault_drake.simulate import load_run

    run = load_run(run_dir, ANIMATED_SIGNALS)
    return run.log, run.scenario


def animate_run(
    run_dir: str | Path, out: str | Path | None = None, *, force: bool = False, fps: float = FPS
) -> Path:
    """Writes the animation page of a run folder (default ``RUN_DIR/animation.html``).

    The file is written to a temporary file and renamed into place; an existing file is
    refused (AnimationError) unless ``force``.
    """
    folder = Path(run_dir)
    path = Path(out) if out is not None else folder / "animation.html"
    if path.suffix.lower() not in (".html", ".htm"):
        raise AnimationError(f"--out {path}: expected a file name ending in .html")
    if path.is_dir():
        raise AnimationError(f"--out {path}: is a folder, expected a file name")
    if path.exists() and not force:  # refuse before the work, and again before the rename
        raise AnimationError(f"--out {path}: already exists; use --force to replace it")
    log, scenario = _read_run(folder)
    page = animation_html(log, scenario, fps=fps)
    if path.exists() and not force:
        raise AnimationError(f"--out {path}: already exists; use --force to replace it")
    return write_atomic(path, page)


def show_animation(
    run: str | Path | tuple[dict[str, np.ndarray], Scenario], *, height: int = 480
) -> Any:
    """The animation inline in a notebook: an IPython HTML object holding the page in an iframe.

    ``run`` is a run folder, or a pair (log, scenario) of a run made in the notebook.
    """
    from IPython.display import HTML

    log, scenario = _read_run(run) if isinstance(run, str | Path) else run
    page = animation_html(log, scenario)
    return HTML(
        f'<div><iframe srcdoc="{html.escape(page, quote=True)}" style="width: 100%; '
        f'height: {int(height)}px; border: 0;"></iframe></div>'
    )


def seek_script(time: float) -> str:
    """A script that pauses a page's animation at ``time`` seconds once it is loaded."""
    return f"""
<script>
(function seek() {{
  var animator = viewer.animator;
  if (animator.actions.length) {{ animator.pause(); animator.seek({float(time)!r}); }}
  else {{ setTimeout(seek, 20); }}
}})();
</script>
"""


def find_chromium() -> str:
    """The headless browser's program; raises AnimationError when none is installed."""
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    raise AnimationError(
        "chromium is not installed (apt-get install chromium; .ci/test installs it)"
    )


def screenshot(
    page: str | Path,
    png: str | Path,
    time: float,
    *,
    size: tuple[int, int] = (960, 640),
    timeout: float = 120.0,
) -> Path:
    """Renders the animation page ``page`` paused at ``time`` seconds to ``png`` (Chromium).

    Chromium runs headless with no GPU (WebGL on its software renderer), a fresh profile and no
    name resolution, so the picture shows what the page draws offline.
    """
    chromium = find_chromium()
    png = Path(png).resolve()
    text = _insert_before_body_end(Path(page).read_text(encoding="utf-8"), seek_script(time))
    with tempfile.TemporaryDirectory(prefix="satfault-chromium-") as tmp:
        seeked = Path(tmp) / "page.html"
        seeked.write_text(text, encoding="utf-8")
        png.unlink(missing_ok=True)
        result = subprocess.run(
            [
                chromium,
                *CHROMIUM_FLAGS,
                f"--user-data-dir={Path(tmp) / 'profile'}",
                f"--window-size={size[0]},{size[1]}",
                "--virtual-time-budget=10000",
                f"--screenshot={png}",
                seeked.as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    if not png.is_file():
        last = (result.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"chromium wrote no screenshot (exit {result.returncode}): {last}")
    return png
