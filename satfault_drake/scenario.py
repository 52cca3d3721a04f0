"""The scenario schema: one dataclass tree, loaded with ``yaml_load_typed``.

A scenario names the robot, the desired trajectory, the control law and its gains, the actuator
limits and fault, the initial conditions, the time model and the simulator settings. Its defaults
are the paper's two-link run of section 4 with the proposed law (Ngo & Liu, JDSMC 2024), so a
scenario file only has to say what differs; the files in ``diagrams/`` spell everything out.

Loading is in two passes, as in Drake's ``hardware_sim.py``: ``yaml_load_typed`` builds the
dataclasses (and rejects unknown keys), then each config class checks its own fields
(:meth:`Scenario.check`). The checks that need the robot (the lists' sizes, the start away
from a singular configuration) run once the robot is built,
:func:`satfault_drake.checks.check_against_robot`, called by ``build_diagram``. Every error
is a :class:`ScenarioError` whose one-line message names the field by its full path in the
file, the value given and what is allowed.
"""

# No `from __future__ import annotations` here: yaml_load_typed reads the fields' real types.

import dataclasses as dc
import importlib
import importlib.resources
import math
import re
import typing
from collections.abc import Callable, Mapping
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load_typed
from pydrake.lcm import DrakeLcmParams
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from satfault_drake.files import (
    MAX_YAML_BYTES,
    MAX_YAML_DEPTH,
    BadInput,
    bundled_names,
    check_argument,
    excerpt,
    not_allowed,
    one_line,
    parse_yaml,
    read_yaml_file,
    refuse_unsafe_yaml,
    scenario_file,
)

# The bundled laws (satfault_drake/laws.py); ``controller.law`` may also be an import path
# ``package.module:NAME`` of a user's :class:`~satfault_drake.laws.Law`.
LAWS = ("ideal", "aux", "proposed")
# The module that resolves a law's name (imported when a scenario is loaded: the law's gains
# config type types ``controller.gains``).
LAWS_MODULE = "satfault_drake.laws"
QR_DDOT_FORMS = ("exact", "paper")
SIGN_FUNCTIONS = ("sgn", "tanh")
TIME_MODELS = ("continuous", "sampled")
# The module of the backends' table (satfault_drake/systems/backends.py, BACKENDS), imported
# when a scenario is checked: the schema names no backend of its own.
BACKENDS_MODULE = "satfault_drake.systems.backends"
# At most this many logged samples (duration / log_period): the log is held in memory.
MAX_LOG_SAMPLES = 10_000_000
# Most steps in a row limits.stall_steps may count.
MAX_STALL_STEPS = 1_000_000_000


REGRESSORS = ("analytic", "from_urdf", "from_urdf_full")
# The bundled URDFs, package data of satfault_drake (`package://satfault_drake/models/...`).
MODELS_DIR = Path(str(importlib.resources.files("satfault_drake"))) / "models"
PACKAGE_PREFIX = "package://satfault_drake/"


class ScenarioError(BadInput):
    """A scenario that cannot run; the message is one line naming the field."""


# --------------------------------------------------------------------------------------------
# The checks each config class makes of its own fields (robot-independent), and of its sizes
# once the robot is built (:meth:`Scenario.check_sizes`, called by
# :func:`satfault_drake.checks.check_against_robot`).


# The ranges of the numbers a scenario gives (every one is bounded, so that no product of
# them overflows): far beyond any arm's, and stated in the messages.
MAX_LENGTH = 1e3  # positions, amplitudes and drifts of X^d [m, m/s], ρ, the base pose [m]
MAX_ANGLE = 1e3  # phases, the base pose's angles [rad]
MAX_FREQUENCY = 1e5  # angular frequencies of X^d [rad/s]
MAX_GAIN = 1e9  # every gain and adaptation rate, K and K_delta
MAX_TORQUE = 1e9  # finite torque limits and friction coefficients [N m, N m s/rad]
MAX_TIME = 1e7  # duration, fault onset, max_step_size [s]
MAX_PERIOD = 1.0  # sample periods: time_model.period, robot.plant_time_step [s]
MASS_SCALE_RANGE = (1e-6, 1e6)


def _require(ok: bool, field: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ScenarioError(not_allowed(field, value, allowed))


def _finite(field: str, value: list[float]) -> None:
    _require(all(math.isfinite(x) for x in value), field, value, "finite numbers")


def _bounded(field: str, value: list[float], bound: float, unit: str) -> None:
    _require(
        all(math.isfinite(x) and abs(x) <= bound for x in value),
        field,
        value,
        f"each entry finite, at most {bound:g} {unit} in size",
    )


def _positive(field: str, value: list[float]) -> None:
    _require(
        all(math.isfinite(x) and 0 < x <= MAX_GAIN for x in value),
        field,
        value,
        f"every entry must be > 0 and <= {MAX_GAIN:g} (a positive-definite diagonal gain)",
    )


def _one_of(field: str, value: str, allowed: tuple[str, ...]) -> None:
    _require(value in allowed, field, value, f"allowed: {', '.join(allowed)}")


@dc.dataclass
class Sizes:
    """The sizes a scenario's lists must have: joints n, task axes p, regressor parameters w."""

    n: int
    p: int
    w: int


_PER = {"n": "one per joint", "p": "one per task axis", "w": "one per regressor parameter"}


def _check_sizes(config: Any, path: str, table: dict[str, str], sizes: Sizes) -> None:
    """Each list field of ``table`` (field -> "n", "p" or "w") has its size."""
    for name, dim in table.items():
        value = getattr(config, name)
        size = getattr(sizes, dim)
        field = f"{path}.{name}"
        _require(len(value) == size, field, value, f"expected {size} entries ({_PER[dim]})")


@dc.dataclass
class RobotConfig:
    # The arm's URDF: a `package://satfault_drake/...` URL for a bundled model, or a file path
    # (a relative path is taken relative to the scenario file).
    urdf: str = "package://satfault_drake/models/two_link.urdf"
    # The frame (a link of the URDF) whose origin is the end effector X = h(q).
    end_effector_frame: str = "ee"
    # The world axes (0 = x, 1 = y, 2 = z) that form the task coordinates X; the two-link arm
    # moves in the world x-z plane, so (x, z) are the paper's (x, y).
    task_axes: list[int] = dc.field(default_factory=lambda: [0, 2])
    # How the regressor Y(q, q̇, q̇r, q̈r) is computed: `analytic` is the hand-derived one of the
    # paper's two-link arm; `from_urdf` is derived from the URDF (satfault_drake/urdf_regressor.py),
    # the inertial entries the URDF gives as zero taken as known zeros; `from_urdf_full` leaves
    # all ten inertial parameters of every body with mass unknown.
    regressor: str = "analytic"
    # MultibodyPlant time step [s]: 0 for a continuous plant, > 0 for a discrete one.
    plant_time_step: float = 0.0
    # Scales every link's mass and rotational inertia as the URDF gives them (a uniform change
    # of density: centres of mass unchanged), for the simulated arm and the controller's model
    # alike, so every lumped parameter, and the true Θ, scales by it. For arms whose inertial
    # data are uncertain, and for sweeps over them; Θ̂(0) stays as `initial.theta_hat` gives it.
    mass_scale: float = 1.0
    # A link of the URDF to weld to the world, for URDFs whose root link is free (most ROS
    # descriptions); "" leaves the URDF as it is. Refused when that link already has a parent
    # joint (the URDF fixes or moves it) or is not in the URDF.
    base_link: str = ""
    # The pose of base_link in the world: [] (the identity), [x, y, z] [m] or
    # [x, y, z, roll, pitch, yaw] [m, rad] (Drake's RollPitchYaw). Only with base_link.
    base_pose: list[float] = dc.field(default_factory=list)
    # Which joints are actuated: `transmissions`, the URDF's <transmission> elements (one per
    # joint is needed), or `all_joints`, one actuator per revolute or prismatic joint, for
    # URDFs without transmissions (refused when the URDF has any). Either way an empty
    # `actuator.u_max: []` takes each joint's <limit effort> from the URDF.
    actuate: str = "transmissions"
    # Folders of the user's own ROS packages (each with its package.xml) whose package:// URLs
    # the URDF uses, meshes for instance; relative paths are relative to the scenario file.
    package_paths: list[str] = dc.field(default_factory=list)
    # Joints welded at a position, {joint name: position [rad or m]}: a gripper's fingers, a
    # redundant joint, both joints of a <mimic> pair (which the controller's model cannot
    # couple: an unlocked <mimic> joint is refused). A locked joint is no longer one of the
    # arm's n joints; its position must lie within its URDF limits.
    lock_joints: dict[str, float] = dc.field(default_factory=dict)
    # Whether the plant holds each joint within its URDF position limits (Drake's joint
    # limits, a discrete plant's: needs plant_time_step > 0). Either way summary.json reports
    # each joint's excursion against its limits, and a run that passes one warns.
    enforce_joint_limits: bool = False

    def check(self, path: str = "robot") -> None:
        _one_of(f"{path}.regressor", self.regressor, REGRESSORS)
        _require(
            0 <= self.plant_time_step <= MAX_PERIOD,
            f"{path}.plant_time_step",
            self.plant_time_step,
            f"must be 0 (continuous) or a positive period of at most {MAX_PERIOD:g} s",
        )
        low, high = MASS_SCALE_RANGE
        _require(
            low <= self.mass_scale <= high,
            f"{path}.mass_scale",
            self.mass_scale,
            f"must be a positive number in [{low:g}, {high:g}] (1 keeps the URDF's masses)",
        )
        _bounded(f"{path}.base_pose", self.base_pose, MAX_LENGTH, "(m or rad)")
        axes = self.task_axes
        _require(
            len(axes) > 0 and all(a in (0, 1, 2) for a in axes),
            f"{path}.task_axes",
            axes,
            "entries must be world axes 0, 1 or 2",
        )
        _require(len(set(axes)) == len(axes), f"{path}.task_axes", axes, "no repeats")
        for name, value in self.lock_joints.items():
            _finite(f"{path}.lock_joints.{name}", [value])
        _require(
            not self.enforce_joint_limits or self.plant_time_step > 0,
            f"{path}.enforce_joint_limits",
            self.enforce_joint_limits,
            "Drake enforces joint limits on a discrete plant only: set robot.plant_time_step "
            "> 0 (e.g. 0.001)",
        )


@dc.dataclass
class HarmonicConfig:
    """One more term a ⊙ sin(ω t + φ) of X^d(t), element-wise (one entry per task axis)."""

    # Amplitude [m].
    amplitude: list[float] = dc.field(default_factory=list)
    # Angular frequency [rad/s].
    frequency: list[float] = dc.field(default_factory=list)
    # Phase [rad].
    phase: list[float] = dc.field(default_factory=list)

    SIZES = {name: "p" for name in ("amplitude", "frequency", "phase")}


@dc.dataclass
class TrajectoryConfig:
    """X^d(t) = center + rate t + amplitude ⊙ sin(frequency t + phase)
    + Σ_k harmonics[k].amplitude ⊙ sin(harmonics[k].frequency t + harmonics[k].phase) [m]."""

    # Constant part of X^d [m].
    center: list[float] = dc.field(default_factory=lambda: [1.2, 1.0])
    # Linear drift of X^d [m/s].
    rate: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    # Amplitude of the sinusoid [m].
    amplitude: list[float] = dc.field(default_factory=lambda: [0.5, 0.3])
    # Angular frequency of the sinusoid [rad/s].
    frequency: list[float] = dc.field(default_factory=lambda: [0.3, 0.3])
    # Phase of the sinusoid [rad]; pi/2 turns a sine into the paper's cosine.
    phase: list[float] = dc.field(default_factory=lambda: [0.0, math.pi / 2])
    # More sinusoids added to X^d, each with one entry per task axis in its amplitude,
    # frequency and phase: with frequencies l·ω_f a finite Fourier series, the exciting
    # trajectory of identification practice (Swevers et al. 1997). Empty: the single sinusoid.
    harmonics: list[HarmonicConfig] = dc.field(default_factory=list)

    SIZES = {name: "p" for name in ("center", "rate", "amplitude", "frequency", "phase")}
    # Each field's range (|entry| at most) and unit, the harmonics' alike.
    BOUNDS = {
        "center": (MAX_LENGTH, "m"), "rate": (MAX_LENGTH, "m/s"), "amplitude": (MAX_LENGTH, "m"),
        "frequency": (MAX_FREQUENCY, "rad/s"), "phase": (MAX_ANGLE, "rad"),
    }  # fmt: skip

    def check(self, path: str = "trajectory") -> None:
        for name in self.SIZES:
            _bounded(f"{path}.{name}", getattr(self, name), *self.BOUNDS[name])
        for k, harmonic in enumerate(self.harmonics):
            for name in HarmonicConfig.SIZES:
                field = f"{path}.harmonics[{k}].{name}"
                _bounded(field, getattr(harmonic, name), *self.BOUNDS[name])

    def check_sizes(self, path: str, sizes: Sizes) -> None:
        _check_sizes(self, path, self.SIZES, sizes)
        for k, harmonic in enumerate(self.harmonics):
            _check_sizes(harmonic, f"{path}.harmonics[{k}]", HarmonicConfig.SIZES, sizes)


class DiagonalGains:
    """The checks of a law's gains config: each list of ``SIZES`` the diagonal of a
    positive-definite matrix (size "n", "p" or "w"), each number of ``SCALARS`` finite and
    >= 0. A law's gains config (a dataclass) derives from it and holds only the gains the law
    reads."""

    SIZES: typing.ClassVar[dict[str, str]] = {}
    SCALARS: typing.ClassVar[tuple[str, ...]] = ()

    def check(self, path: str = "controller.gains") -> None:
        for name in self.SIZES:
            _positive(f"{path}.{name}", getattr(self, name))
        for name in self.SCALARS:
            value = getattr(self, name)
            _require(
                0 <= value <= MAX_GAIN,
                f"{path}.{name}",
                value,
                f"must be finite and >= 0, at most {MAX_GAIN:g}",
            )

    def check_sizes(self, path: str, sizes: Sizes) -> None:
        _check_sizes(self, path, self.SIZES, sizes)


@dc.dataclass
class IdealGains(DiagonalGains):
    """The gains of law (2), each the diagonal of its matrix."""

    # K_s, per joint, in (2).
    K_s: list[float] = dc.field(default_factory=lambda: [5.0, 5.0])
    # K_J, per task axis, in the term J^T K_J J s.
    K_J: list[float] = dc.field(default_factory=lambda: [2.0, 2.0])
    # lambda, per task axis, in q̇r = J⁺(Ẋ^d − λ e).
    lam: list[float] = dc.field(default_factory=lambda: [20.0, 20.0])
    # Gamma, per parameter: adaptation gain of Θ̂ in (2).
    Gamma: list[float] = dc.field(default_factory=lambda: [10.0, 10.0, 10.0, 10.0])

    SIZES: typing.ClassVar[dict[str, str]] = {"K_s": "n", "K_J": "p", "lam": "p", "Gamma": "w"}


@dc.dataclass
class AuxGains(DiagonalGains):
    """The gains of the auxiliary filter (5) with law (6), each the diagonal of its matrix."""

    # K_s, per joint, in (6); the condition below (12) asks K_s > I.
    K_s: list[float] = dc.field(default_factory=lambda: [5.0, 5.0])
    # K_J, per task axis, in the term J^T K_J J s.
    K_J: list[float] = dc.field(default_factory=lambda: [2.0, 2.0])
    # K_P, per joint: weight of xi in (6).
    K_P: list[float] = dc.field(default_factory=lambda: [1.0, 1.0])
    # K_xi, per joint: decay of the filter (5).
    K_xi: list[float] = dc.field(default_factory=lambda: [3.0, 3.0])
    # lambda, per task axis, in q̇r = J⁺(Ẋ^d − λ e).
    lam: list[float] = dc.field(default_factory=lambda: [20.0, 20.0])
    # Gamma, per parameter: adaptation gain of Θ̂ in (2).
    Gamma: list[float] = dc.field(default_factory=lambda: [10.0, 10.0, 10.0, 10.0])

    SIZES: typing.ClassVar[dict[str, str]] = {
        "K_s": "n", "K_J": "p", "K_P": "n", "K_xi": "n", "lam": "p", "Gamma": "w",
    }  # fmt: skip


@dc.dataclass
class GainsConfig(DiagonalGains):
    """The gains of the proposed law (15)-(21), each the diagonal of its matrix (the paper's
    gains are diagonal)."""

    # K_s, per joint, in (17); condition (20) asks K_s > I.
    K_s: list[float] = dc.field(default_factory=lambda: [5.0, 5.0])
    # K_J, per task axis, in the term J^T K_J J s.
    K_J: list[float] = dc.field(default_factory=lambda: [2.0, 2.0])
    # K_P, per joint: weight of xi in (17).
    K_P: list[float] = dc.field(default_factory=lambda: [1.0, 1.0])
    # K_xi, per joint: decay of the filter (15); condition (21) asks K_xi > (I + K_P^2)/2.
    K_xi: list[float] = dc.field(default_factory=lambda: [3.0, 3.0])
    # lambda, per task axis, in q̇r = J⁺(Ẋ^d − λ e).
    lam: list[float] = dc.field(default_factory=lambda: [20.0, 20.0])
    # Gamma, per parameter: adaptation gain of Θ̂ in (19).
    Gamma: list[float] = dc.field(default_factory=lambda: [10.0, 10.0, 10.0, 10.0])
    # Gamma_delta, per joint: adaptation gain of δ̂ in (18).
    Gamma_delta: list[float] = dc.field(default_factory=lambda: [1.0, 1.0])
    # K: gating exponent of the Θ̂ law (19), exp(-K ||xi||) (PAPER.md 4.2).
    K: float = 100.0
    # K_delta: gating exponent of the δ̂ law (18), exp(-K_delta ||xi||).
    K_delta: float = 100.0

    SIZES: typing.ClassVar[dict[str, str]] = {
        "K_s": "n", "K_J": "p", "K_P": "n", "K_xi": "n", "lam": "p", "Gamma": "w",
        "Gamma_delta": "n",
    }  # fmt: skip
    SCALARS: typing.ClassVar[tuple[str, ...]] = ("K", "K_delta")


ProposedGains = GainsConfig


_IMPORT_PATH = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*")


@dc.dataclass
class ControllerConfig:
    # `ideal` = law (2); `aux` = filter (5) with law (6); `proposed` = (15)-(21); or a
    # user's law by its import path, `package.module:NAME` (satfault_drake/laws.py, Law).
    law: str = "proposed"
    # The law's own gains (its gains config type: GainsConfig for the proposed law,
    # AuxGains, IdealGains, a user law's own); a gain the law does not read is ignored with
    # a warning.
    gains: GainsConfig = dc.field(default_factory=GainsConfig)
    # Reference acceleration: `exact` is d/dt of q̇r (the proof needs it), `paper` the printed
    # J⁺(Ẍ^d − λ ė) (PAPER.md 4.1).
    qr_ddot: str = "exact"
    # The switching function in K_P xi ⊙ sgn(s) of (17): `sgn` as printed, or `tanh` = tanh(s/ε).
    sign_function: str = "sgn"
    # ε of the `tanh` variant [rad/s].
    tanh_epsilon: float = 0.01
    # Upper bound of the projection of δ̂ onto [0, delta_hat_max] (PAPER.md 4.4).
    delta_hat_max: float = 0.95
    # ν of the auxiliary filter (5): ξ̇ = 0 while ||ξ|| <= ν.
    nu: float = 1e-3
    # Damping ρ [m] of the pseudo-inverse in q̇r: J⁺ = Jᵀ(JJᵀ + ρ²I)⁻¹ (damped least squares,
    # which keeps q̇r bounded near a singular configuration); 0 is the paper's J⁻¹ or Jᵀ(JJᵀ)⁻¹.
    damping: float = 0.0

    def check(self, path: str = "controller") -> None:
        _require(
            self.law in LAWS or _IMPORT_PATH.fullmatch(self.law) is not None,
            f"{path}.law",
            self.law,
            f"allowed: {', '.join(LAWS)}, or a law's import path package.module:NAME",
        )
        _one_of(f"{path}.qr_ddot", self.qr_ddot, QR_DDOT_FORMS)
        _one_of(f"{path}.sign_function", self.sign_function, SIGN_FUNCTIONS)
        self.gains.check(f"{path}.gains")
        _require(
            0 < self.delta_hat_max < 1,
            f"{path}.delta_hat_max",
            self.delta_hat_max,
            "must be in (0, 1)",
        )
        _require(0 < self.nu <= MAX_GAIN, f"{path}.nu", self.nu, f"must be > 0 and <= {MAX_GAIN:g}")
        _require(
            0 <= self.damping <= MAX_LENGTH,
            f"{path}.damping",
            self.damping,
            f"must be finite and >= 0, at most {MAX_LENGTH:g} [m]",
        )
        _require(
            0 < self.tanh_epsilon <= MAX_FREQUENCY,
            f"{path}.tanh_epsilon",
            self.tanh_epsilon,
            f"must be > 0 and <= {MAX_FREQUENCY:g} [rad/s]",
        )

    def check_sizes(self, path: str, sizes: Sizes) -> None:
        self.gains.check_sizes(f"{path}.gains", sizes)


@dc.dataclass
class ActuatorConfig:
    """The actuator (3)-(4): applied torque = sat((1 − δ) ⊙ τᵖ), limits ±u_max."""

    # Torque limits ū per joint [N m]; .inf means no saturation; [] takes each joint's
    # <limit effort> from the URDF (refused when a joint has none).
    u_max: list[float] = dc.field(default_factory=lambda: [25.0, 25.0])
    # Loss of effectiveness δ per joint, each in [0, 1).
    delta: list[float] = dc.field(default_factory=lambda: [0.2, 0.3])
    # Time [s] from which the fault δ acts (δ = 0 before it).
    fault_onset: float = 0.0

    SIZES = {"u_max": "n", "delta": "n"}

    def check(self, path: str = "actuator") -> None:
        _require(
            all(0 < u <= MAX_TORQUE or u == math.inf for u in self.u_max),
            f"{path}.u_max",
            self.u_max,
            f"every limit must be > 0 and <= {MAX_TORQUE:g} N·m (.inf for no saturation)",
        )
        _require(all(0 <= d < 1 for d in self.delta), f"{path}.delta", self.delta, "each in [0, 1)")
        _require(
            0 <= self.fault_onset <= MAX_TIME,
            f"{path}.fault_onset",
            self.fault_onset,
            f"must be >= 0 and <= {MAX_TIME:g} [s]",
        )

    def check_sizes(self, path: str, sizes: Sizes) -> None:
        _check_sizes(self, path, self.SIZES, sizes)


@dc.dataclass
class InitialConfig:
    # Joint angles q(0) [rad].
    q: list[float] = dc.field(default_factory=lambda: [-0.15, 1.5])
    # Joint velocities q̇(0) [rad/s].
    v: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    # Parameter estimate Θ̂(0).
    theta_hat: list[float] = dc.field(default_factory=lambda: [2.0, 1.0, 1.0, 1.0])
    # Fault estimate δ̂(0) (proposed law only).
    delta_hat: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    # Filter state ξ(0) (aux and proposed laws).
    xi: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])

    SIZES = {"q": "n", "v": "n", "theta_hat": "w", "delta_hat": "n", "xi": "n"}

    def check(self, path: str = "initial") -> None:
        for name in self.SIZES:
            _finite(f"{path}.{name}", getattr(self, name))

    def check_sizes(self, path: str, sizes: Sizes) -> None:
        _check_sizes(self, path, self.SIZES, sizes)


@dc.dataclass
class TimeModelConfig:
    # `continuous`: the controller's states are continuous and integrated with the plant;
    # `sampled`: they are discrete at `period`, and a zero-order hold feeds the actuator.
    kind: str = "continuous"
    # Sample period [s] of the `sampled` model.
    period: float = 0.001

    def check(self, path: str = "time_model") -> None:
        _one_of(f"{path}.kind", self.kind, TIME_MODELS)
        _require(
            0 < self.period <= MAX_PERIOD,
            f"{path}.period",
            self.period,
            f"must be > 0 and <= {MAX_PERIOD:g} [s]",
        )


# --------------------------------------------------------------------------------------------
# The device's effects (systems/sensing.py, joint_friction.py, actuation.py): each section is
# optional, and a scenario without it runs the loop exactly as without the effect's block.

VELOCITY_ESTIMATES = ("difference", "exact")
# Most encoder counts per revolution (a 40-bit encoder).
MAX_COUNTS = 2.0**40


@dc.dataclass
class SensingConfig:
    """Encoders sampled at the servo rate (``time_model.period``) and quantized, and a
    velocity estimate from the differentiated positions through a low-pass filter; the
    controller receives (q̃, v̂), the plant and the log's q, v stay the true ones."""

    # Encoder counts per joint revolution, one per joint; q̃ = Δ·⌊q/Δ + ½⌋, Δ = 2π/counts.
    # 0 gives the exact q.
    counts_per_revolution: list[float] = dc.field(default_factory=list)
    # `difference`: v̂ from the differentiated q̃, (q̃[k] − q̃[k−1])/T, through the low-pass
    # filter; `exact`: the plant's q̇ (an ideal tachometer; no filter).
    velocity: str = "difference"
    # Cut-off frequency of the low-pass filter [Hz]; .inf passes the raw difference.
    cutoff_hz: float = 50.0
    # Order of the low-pass filter: 1, or 2 (two identical first-order sections).
    order: int = 1

    SIZES = {"counts_per_revolution": "n"}

    def check(self, path: str = "sensing") -> None:
        _require(
            all(0 <= c <= MAX_COUNTS for c in self.counts_per_revolution),
            f"{path}.counts_per_revolution",
            self.counts_per_revolution,
            f"each >= 0 and <= {MAX_COUNTS:g} (0: exact positions)",
        )
        _one_of(f"{path}.velocity", self.velocity, VELOCITY_ESTIMATES)
        _require(
            0 < self.cutoff_hz <= MAX_FREQUENCY or self.cutoff_hz == math.inf,
            f"{path}.cutoff_hz",
            self.cutoff_hz,
            f"must be > 0 and <= {MAX_FREQUENCY:g} [Hz] (.inf: no filter)",
        )
        _require(self.order in (1, 2), f"{path}.order", self.order, "allowed: 1, 2")

    def check_sizes(self, path: str, sizes: Sizes) -> None:
        _check_sizes(self, path, self.SIZES, sizes)


@dc.dataclass
class FrictionConfig:
    """Joint friction on the plant, τ_f = −(b ⊙ q̇ + F_c ⊙ tanh(q̇/v_s)), a viscous and a
    regularized Coulomb term; the controller does not model it."""

    # Viscous coefficients b per joint [N m s/rad], each >= 0.
    viscous: list[float] = dc.field(default_factory=list)
    # Coulomb friction torques F_c per joint [N m], each >= 0.
    coulomb: list[float] = dc.field(default_factory=list)
    # Regularization velocity v_s of tanh(q̇/v_s) [rad/s], > 0: the Coulomb term reaches 76 %
    # of F_c at |q̇| = v_s.
    velocity_scale: float = 1.0e-3

    SIZES = {"viscous": "n", "coulomb": "n"}

    def check(self, path: str = "friction") -> None:
        for name in ("viscous", "coulomb"):
            value = getattr(self, name)
            _require(
                all(0 <= c <= MAX_TORQUE for c in value),
                f"{path}.{name}",
                value,
                f"each >= 0 and <= {MAX_TORQUE:g}",
            )
        _require(
            1 / MAX_FREQUENCY <= self.velocity_scale <= MAX_FREQUENCY,
            f"{path}.velocity_scale",
            self.velocity_scale,
            f"must be in [{1 / MAX_FREQUENCY:g}, {MAX_FREQUENCY:g}] [rad/s]",
        )

    def check_sizes(self, path: str, sizes: Sizes) -> None:
        _check_sizes(self, path, self.SIZES, sizes)


@dc.dataclass
class ActuationConfig:
    """The command as the device sends it: delayed by whole servo periods (the computation
    delay) and quantized by the DAC, before the actuator's saturation and fault."""

    # Delay of the command in servo periods (time_model.period): 0 or 1.
    delay_periods: int = 1
    # DAC resolution in bits over ±ū_i (step 2ū_i / 2^bits, ū finite); 0: no quantization.
    dac_bits: int = 0

    def check(self, path: str = "actuation") -> None:
        _require(
            self.delay_periods in (0, 1), f"{path}.delay_periods", self.delay_periods, "0 or 1"
        )
        _require(
            0 <= self.dac_bits <= 32, f"{path}.dac_bits", self.dac_bits, "in [0, 32] (0: none)"
        )


# LCM on this host only (loopback multicast, time-to-live 0): the two-process run's default.
LOOPBACK_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"


def _default_lcm_buses() -> dict[str, DrakeLcmParams]:
    return {"default": DrakeLcmParams(lcm_url=LOOPBACK_LCM_URL)}


@dc.dataclass
class FaultInjectionConfig:
    """Faults the device process injects into its messages (tests, robustness studies)."""

    # Fraction of messages dropped, each direction (statuses not sent, commands discarded on
    # arrival), in [0, 1).
    drop_fraction: float = 0.0
    # Delay added to every command before the device may use it [s].
    delay: float = 0.0
    # A further delay drawn uniformly from [0, jitter] for each command [s].
    jitter: float = 0.0
    # Seed of the drops and the jitter.
    seed: int = 0

    def check(self, path: str) -> None:
        _require(
            0 <= self.drop_fraction < 1,
            f"{path}.drop_fraction",
            self.drop_fraction,
            "in [0, 1)",
        )
        for name in ("delay", "jitter"):
            value = getattr(self, name)
            _require(
                math.isfinite(value) and 0 <= value <= 1, f"{path}.{name}", value, "in [0, 1] [s]"
            )


@dc.dataclass
class DeviceConfig:
    """The two processes of ``satfault device`` and ``satfault control``: their LCM bus
    (Drake's LcmBuses config), channels and timeouts (satfault_drake/device/)."""

    # Drake's LcmBuses config: bus name -> DrakeLcmParams (lcm_url, channel_suffix).
    lcm_buses: dict[str, DrakeLcmParams] = dc.field(default_factory=_default_lcm_buses)
    # The bus of lcm_buses both channels are on.
    bus: str = "default"
    # Channel of the device's status (drake lcmt_panda_status), one per servo period.
    status_channel: str = "SATFAULT_STATUS"
    # Channel of the controller's command (drake lcmt_panda_command, torques).
    command_channel: str = "SATFAULT_COMMAND"
    # The device applies zero torque while its last command was computed from a status more
    # than this many servo periods old.
    command_timeout_periods: int = 3
    # The controller stops (`lost_device`) after this many servo periods with no new status.
    status_timeout_periods: int = 20
    # Wall time [s] the device waits for a first command, and the controller for a first
    # status, before giving up.
    start_timeout: float = 10.0
    # --lockstep: wall time [s] either side waits for the other's message of a period.
    lockstep_timeout: float = 2.0
    faults: FaultInjectionConfig = dc.field(default_factory=FaultInjectionConfig)

    def check(self, path: str = "device") -> None:
        _require(
            self.bus in self.lcm_buses,
            f"{path}.bus",
            self.bus,
            f"a bus of {path}.lcm_buses ({', '.join(self.lcm_buses) or 'none given'})",
        )
        for name in ("status_channel", "command_channel"):
            value = getattr(self, name)
            _require(bool(re.fullmatch(r"[A-Za-z0-9_]{1,64}", value)), f"{path}.{name}", value,
                     "1 to 64 letters, digits or _")  # fmt: skip
        _require(self.status_channel != self.command_channel, f"{path}.command_channel",
                 self.command_channel, "a channel other than status_channel")  # fmt: skip
        for name in ("command_timeout_periods", "status_timeout_periods"):
            value = getattr(self, name)
            _require(1 <= value <= 10_000, f"{path}.{name}", value, "in [1, 10000]")
        for name in ("start_timeout", "lockstep_timeout"):
            value = getattr(self, name)
            _require(
                math.isfinite(value) and 0 < value <= 3600, f"{path}.{name}", value,
                "in (0, 3600] [s]",
            )  # fmt: skip
        self.faults.check(f"{path}.faults")


@dc.dataclass
class LimitsConfig:
    """When a run is stopped before its duration: the state, the estimates, the wall clock.

    A run that crosses a limit ends with that status in summary.json (``diverged``,
    ``singular``, ``wall_clock_limit``, ``stalled``) and the time it happened; its log up to
    then is kept.
    """

    # Largest |q̇_i| [rad/s] before the run counts as diverged.
    max_velocity: float = 1.0e3
    # Largest |entry| of Θ̂ and ξ before the run counts as diverged.
    max_estimate: float = 1.0e6
    # Largest condition number of J (σ_max/σ_min): a start beyond it is refused, and a run
    # reaching it stops as `singular` (unless controller.damping > 0 keeps q̇r bounded).
    max_jacobian_condition: float = 100.0
    # Wall-clock budget of the simulation [s]; .inf for the default cap below.
    max_wall_time: float = math.inf
    # The default cap when max_wall_time is .inf: 60 s plus this many wall seconds per
    # simulated second (60 s + 60 × duration); .inf (with max_wall_time .inf) for no cap.
    wall_time_per_second: float = 60.0
    # A run stops as `stalled` when its integrator takes stall_steps steps in a row, each
    # shorter than stall_step_size [s] (a stiff or stuck run); stall_step_size = 0 never does.
    # The floor is also kept at most 1/100 of simulator.max_step_size and time_model.period.
    # The steps are counted in windows of stall_steps (and a few more), so a stall is seen
    # within twice stall_steps steps.
    stall_step_size: float = 1.0e-5
    stall_steps: int = 5000
    # Smallest step [s] the integrator's error control may take; a run that needs a smaller
    # one stops as `integrator_failure`. 0 leaves Drake's own floor (near machine precision).
    min_step_size: float = 0.0

    def wall_time_cap(self, duration: float) -> float:
        """A run's wall-clock budget [s]: max_wall_time, or 60 s + per second × duration."""
        if math.isfinite(self.max_wall_time):
            return self.max_wall_time
        return 60.0 + self.wall_time_per_second * duration

    def check(self, path: str = "limits") -> None:
        for name in ("max_velocity", "max_estimate", "max_jacobian_condition"):
            value = getattr(self, name)
            _require(
                value > 0 and not math.isnan(value),
                f"{path}.{name}",
                value,
                "must be > 0 (or .inf)",
            )
        _require(
            self.max_wall_time > 0 and not math.isnan(self.max_wall_time),
            f"{path}.max_wall_time",
            self.max_wall_time,
            "must be > 0 [s] (or .inf)",
        )
        _require(
            self.wall_time_per_second > 0 and not math.isnan(self.wall_time_per_second),
            f"{path}.wall_time_per_second",
            self.wall_time_per_second,
            "must be > 0 (or .inf)",
        )
        _require(
            0 <= self.stall_step_size < math.inf,
            f"{path}.stall_step_size",
            self.stall_step_size,
            "must be >= 0 [s] and finite (0: never stalled)",
        )
        _require(
            1 <= self.stall_steps <= MAX_STALL_STEPS,
            f"{path}.stall_steps",
            self.stall_steps,
            f"must be >= 1 and <= {MAX_STALL_STEPS:g}",
        )


def _default_simulator() -> SimulatorConfig:
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        max_step_size=0.01,
        accuracy=1e-7,
        use_error_control=True,
    )


# The integration schemes a scenario may name: Drake's own list.
INTEGRATION_SCHEMES = tuple(GetIntegrationSchemes())


@dc.dataclass
class Scenario:
    # A short name, used in summaries and figure titles.
    name: str = "proposed_sat_fault"
    # One line saying what the run shows.
    description: str = ""
    robot: RobotConfig = dc.field(default_factory=RobotConfig)
    trajectory: TrajectoryConfig = dc.field(default_factory=TrajectoryConfig)
    controller: ControllerConfig = dc.field(default_factory=ControllerConfig)
    actuator: ActuatorConfig = dc.field(default_factory=ActuatorConfig)
    initial: InitialConfig = dc.field(default_factory=InitialConfig)
    time_model: TimeModelConfig = dc.field(default_factory=TimeModelConfig)
    # Drake's integrator settings (integration_scheme, accuracy, max_step_size, ...).
    simulator: SimulatorConfig = dc.field(default_factory=_default_simulator)
    limits: LimitsConfig = dc.field(default_factory=LimitsConfig)
    # The device's effects, each optional (absent: not modelled): encoders and velocity
    # estimate, joint friction, the command's delay and DAC.
    sensing: SensingConfig | None = None
    friction: FrictionConfig | None = None
    actuation: ActuationConfig | None = None
    # The two-process run (`satfault device`, `satfault control`) over LCM; absent: defaults.
    device: DeviceConfig | None = None
    # How the blocks run: `symbolic`, each block's equation as a Drake SymbolicVectorSystem
    # evaluated in C++ (fast); `python`, each block a Python LeafSystem (readable, for
    # stepping through a block); `fused`, the controller's blocks composed into a few
    # SymbolicVectorSystems (one system, not one per block, for sweeps and benchmarks);
    # `compiled`, the fused loop compiled to machine code by the machine's C compiler when the
    # diagram is built (fastest; needs cc, gcc or clang); `fastest`, compiled where a C
    # compiler is found, else fused (with a one-line warning). All are generated from each
    # block's one declaration (systems/block.py), for every arm (the Newton–Euler arms' from
    # their staged regressor, rnea_symbolic.py).
    backend: str = "symbolic"
    # Simulated duration [s].
    duration: float = 30.0
    # Period of the logged samples [s]; the log does not depend on the integrator's steps.
    log_period: float = 0.01

    def check(self) -> None:
        """Checks every field that needs no robot, raising :class:`ScenarioError`.

        The sizes of the lists, and the start configuration, are checked against the robot
        once it is built (:func:`satfault_drake.checks.check_against_robot`).
        """
        self.robot.check("robot")
        self.trajectory.check("trajectory")
        self.controller.check("controller")
        self.actuator.check("actuator")
        self.initial.check("initial")
        c, i = self.controller, self.initial
        _require(
            all(0 <= d <= c.delta_hat_max for d in i.delta_hat),
            "initial.delta_hat",
            i.delta_hat,
            f"each in [0, controller.delta_hat_max = {c.delta_hat_max}]",
        )
        _one_of("backend", self.backend, backend_names())
        self.time_model.check("time_model")
        _require(
            0 < self.duration <= MAX_TIME,
            "duration",
            self.duration,
            f"must be > 0 and <= {MAX_TIME:g} [s]",
        )
        _require(
            0 < self.log_period <= self.duration,
            "log_period",
            self.log_period,
            f"must be > 0 and <= duration ({self.duration} s)",
        )
        samples = self.duration / self.log_period
        _require(
            samples <= MAX_LOG_SAMPLES,
            "log_period",
            self.log_period,
            f"gives {samples:.3g} samples over {self.duration} s; at most {MAX_LOG_SAMPLES:.0e}",
        )
        s = self.simulator
        _one_of("simulator.integration_scheme", s.integration_scheme, INTEGRATION_SCHEMES)
        _require(
            s.accuracy > 0 and s.max_step_size > 0,
            "simulator",
            f"accuracy={s.accuracy}, max_step_size={s.max_step_size}",
            "both must be > 0",
        )
        _require(s.accuracy <= 1, "simulator.accuracy", s.accuracy, "must be > 0 and <= 1")
        _require(
            s.max_step_size <= MAX_TIME,
            "simulator.max_step_size",
            s.max_step_size,
            f"must be > 0 and <= {MAX_TIME:g} [s]",
        )
        _require(
            0 <= s.target_realtime_rate <= MAX_GAIN,
            "simulator.target_realtime_rate",
            s.target_realtime_rate,
            f"must be >= 0 and <= {MAX_GAIN:g} (0: as fast as it goes)",
        )
        # (a run starts at t = 0: the log, the trajectory and the fault onset count from it)
        _require(s.start_time == 0, "simulator.start_time", s.start_time, "must be 0 [s]")
        self.limits.check("limits")
        self._check_device()
        lim = self.limits
        self._check_pacing(s.target_realtime_rate, lim.wall_time_cap(self.duration))
        _require(
            math.isfinite(lim.min_step_size) and 0 <= lim.min_step_size <= s.max_step_size,
            "limits.min_step_size",
            lim.min_step_size,
            f"must be in [0, simulator.max_step_size = {s.max_step_size}] [s]",
        )

    def _check_pacing(self, rate: float, cap: float) -> None:
        """simulator.target_realtime_rate: a paced run must end within its wall-time cap."""
        field = "simulator.target_realtime_rate"
        _require(
            math.isfinite(rate) and rate >= 0,
            field,
            rate,
            "must be finite and >= 0 (simulated seconds per wall second; 0: unpaced)",
        )
        paced = self.duration / rate if rate > 0 else 0.0
        _require(
            paced <= cap,
            field,
            rate,
            f"it paces the {self.duration:g} s run over {paced:.3g} s of wall time, past its "
            f"wall-time cap of {cap:.3g} s (limits.max_wall_time); allowed: 0 (unpaced) or at "
            f"least {self.duration / cap:.3g}, or raise limits.max_wall_time",
        )

    def _check_device(self) -> None:
        """The device's sections: their own fields, and what they need of the others."""
        for name in ("sensing", "friction", "actuation", "device"):
            section = getattr(self, name)
            if section is not None:
                section.check(name)
        for name in ("sensing", "actuation"):
            _require(
                getattr(self, name) is None or self.time_model.kind == "sampled",
                "time_model.kind",
                self.time_model.kind,
                f"{name}: needs `sampled` (the servo rate is time_model.period)",
            )
        if self.actuation is not None and self.actuation.dac_bits > 0:
            _require(
                all(math.isfinite(u) for u in self.actuator.u_max),
                "actuation.dac_bits",
                self.actuation.dac_bits,
                "the DAC spans ±actuator.u_max, which must then be finite",
            )

    def check_sizes(self, sizes: Sizes) -> None:
        """Checks every list's size against the robot's n, p and w."""
        self.trajectory.check_sizes("trajectory", sizes)
        self.controller.check_sizes("controller", sizes)
        self.actuator.check_sizes("actuator", sizes)
        self.initial.check_sizes("initial", sizes)
        for name in ("sensing", "friction"):
            section = getattr(self, name)
            if section is not None:
                section.check_sizes(name, sizes)


# --------------------------------------------------------------------------------------------
# Loading.


def _optional_of(tp: Any) -> Any:
    """X for ``X | None`` (an optional section), else ``tp``."""
    args = typing.get_args(tp)
    if args and type(None) in args and len(args) == 2:
        return next(a for a in args if a is not type(None))
    return tp


def _schema_fields(schema: type) -> dict[str, Any]:
    schema = _optional_of(schema)
    if dc.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dc.fields(schema)}
    if hasattr(schema, "__fields__"):
        return {f.name: f.type for f in schema.__fields__}
    return {}


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is list:
        return f"a list of {_type_name(typing.get_args(tp)[0])}"
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false"}.get(
        tp, "a mapping"
    )


def _check_raw(data: Any, schema: Any, path: str) -> None:
    """Checks raw YAML data against the schema, so errors name the full path of the field."""
    if _optional_of(schema) is not schema:
        if data is None:
            return
        schema = _optional_of(schema)
    fields = _schema_fields(schema) if isinstance(schema, type) else {}
    if fields:
        if not isinstance(data, dict):
            raise ScenarioError(f"{path or 'scenario'}: expected a mapping, got {excerpt(data)}")
        for key, value in data.items():
            full = f"{path}.{key}" if path else str(key)
            if key not in fields:
                if not path and schema is Scenario and {"scenarios", "axes"} & set(data):
                    raise ScenarioError(
                        "this is a sweep file (it has scenarios: and axes:), not a scenario; "
                        "run it with `satfault sweep FILE`"
                    )
                allowed = ", ".join(fields)
                raise ScenarioError(f"{full}: unknown field; allowed here: {allowed}")
            _check_raw(value, fields[key], full)
        return
    origin = typing.get_origin(schema)
    if origin is dict:
        if not isinstance(data, dict):
            raise ScenarioError(f"{path}: expected a mapping, got {excerpt(data)}")
        _, item = typing.get_args(schema)
        for key, value in data.items():
            if not isinstance(key, str):
                raise ScenarioError(f"{path}: expected names as keys, got {excerpt(key)}")
            _check_raw(value, item, f"{path}.{key}")
        return
    if origin is list:
        if not isinstance(data, list):
            raise ScenarioError(f"{path}: expected {_type_name(schema)}, got {excerpt(data)}")
        (item,) = typing.get_args(schema)
        for i, value in enumerate(data):
            _check_raw(value, item, f"{path}[{i}]")
        return
    problem = _leaf_problem(data, schema, path)
    if problem is not None:
        raise ScenarioError(problem)


# A text field holds text: no lone surrogates (half of a UTF-16 pair, which no file name,
# terminal or UTF-8 file can take) and no control characters; a description may hold tabs
# and line breaks.
_NOT_TEXT = re.compile("[\ud800-\udfff\x00-\x1f\x7f-\x9f]")
_NOT_TEXT_OF_DESCRIPTION = re.compile("[\ud800-\udfff\x00-\x08\x0b-\x1f\x7f-\x9f]")


def _is_number(v: Any) -> bool:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        float(v)  # an integer beyond the range of a float does not fit
    except OverflowError:
        return False
    return True


def _leaf_problem(value: Any, tp: Any, path: str) -> str | None:
    """Why ``value`` cannot be a field of type ``tp`` (a number, an integer, a text, true or
    false), as a one-line message naming ``path``; None when it can."""
    ok: Callable[[Any], bool] | None = {
        float: _is_number,
        int: lambda v: isinstance(v, int) and not isinstance(v, bool),
        str: lambda v: isinstance(v, str),
        bool: lambda v: isinstance(v, bool),
    }.get(tp)
    if ok is not None and not ok(value):
        if tp is float and isinstance(value, int) and not isinstance(value, bool):
            return not_allowed(path, value, "a number within a float's range (about 1.8e308)")
        return f"{path}: expected {_type_name(tp)}, got {excerpt(value)}"
    if isinstance(value, str):
        text = _NOT_TEXT_OF_DESCRIPTION if path.endswith("description") else _NOT_TEXT
        bad = text.search(value)
        if bad is not None:
            what = "a lone surrogate" if bad[0] >= "\ud800" else "a control character"
            return not_allowed(
                path,
                value,
                f"text without control characters or lone surrogates ({what}, "
                f"{bad[0]!r}, at character {bad.start()})",
            )
    return None


def plain_value(value: Any, path: str, depth: int = 0) -> Any:
    """A value given by a program as YAML would give it: numpy numbers and arrays as Python
    numbers and lists, tuples as lists, subclasses of bool, int, float and str as those.

    Other objects are left as they are, for the checks to refuse naming ``path``. Raises
    :class:`ScenarioError` for lists and mappings nested deeper than ``MAX_YAML_DEPTH``.
    """
    if depth > MAX_YAML_DEPTH:
        raise ScenarioError(
            f"{path}: lists and mappings nested more than {MAX_YAML_DEPTH} levels deep are not "
            f"allowed; at most {MAX_YAML_DEPTH} (the schema's fields nest a few)"
        )
    if isinstance(value, np.ndarray | np.generic):
        value = value.tolist()  # (a numpy scalar's tolist() is its Python value)
    for kind in (bool, int, float, str):  # bool first: a bool is an int
        if isinstance(value, kind):
            return kind(value)
    if isinstance(value, list | tuple):
        return [plain_value(v, f"{path}[{i}]", depth + 1) for i, v in enumerate(value)]
    if isinstance(value, dict):
        return {k: plain_value(v, f"{path}.{k}", depth + 1) for k, v in value.items()}
    return value


def check_types(config: Any, path: str = "scenario") -> None:
    """Checks that a config object's fields (a :class:`Scenario`, as a program may have set
    them) hold values of their types, and makes them the values a loaded scenario holds.

    Numpy numbers and arrays become Python numbers and lists, an integer given to a number
    field a float. Raises :class:`ScenarioError` naming the field. Drake's own configs
    (``simulator``) type their fields themselves.
    """
    hints = typing.get_type_hints(type(config))
    for f in dc.fields(config):
        full = f.name if path == "scenario" else f"{path}.{f.name}"
        setattr(config, f.name, _checked(getattr(config, f.name), hints[f.name], full))


def check_scenario_argument(scenario: Any, function: str) -> "Scenario":
    """A scenario handed to the public function ``function``, checked as a loaded one is: its
    type, each field's type (:func:`check_types`) and value (:meth:`Scenario.check`).

    Raises :class:`ScenarioError`, one line naming the argument or the field.
    """
    check_argument(
        function,
        "scenario",
        scenario,
        isinstance(scenario, Scenario),
        "a Scenario (load_scenario(FILE_OR_NAME) makes one)",
        ScenarioError,
    )
    check_types(scenario)
    scenario.check()
    return typing.cast(Scenario, scenario)


def _checked(value: Any, tp: Any, path: str) -> Any:
    if _optional_of(tp) is not tp:
        if value is None:
            return None
        tp = _optional_of(tp)
    if isinstance(tp, type) and (dc.is_dataclass(tp) or hasattr(tp, "__fields__")):
        if issubclass(tp, DiagonalGains) and isinstance(value, DiagonalGains):
            tp = type(value)  # each law's own gains (its law is checked against them)
        if not isinstance(value, tp):
            raise ScenarioError(f"{path}: expected a {tp.__name__}, got {excerpt(value)}")
        if dc.is_dataclass(tp):
            check_types(value, path)
        return value
    value = plain_value(value, path)
    if typing.get_origin(tp) is list:
        if not isinstance(value, list):
            raise ScenarioError(f"{path}: expected {_type_name(tp)}, got {excerpt(value)}")
        (item,) = typing.get_args(tp)
        return [_checked(v, item, f"{path}[{i}]") for i, v in enumerate(value)]
    problem = _leaf_problem(value, tp, path)
    if problem is not None:
        raise ScenarioError(problem)
    return float(value) if tp is float else value


def _resolve_paths(scenario: Scenario, base_dir: Path) -> None:
    urdf = scenario.robot.urdf
    if not urdf.startswith("package://") and not Path(urdf).is_absolute():
        scenario.robot.urdf = str((base_dir / urdf).resolve())
    scenario.robot.package_paths = [
        str((base_dir / folder).resolve()) if not Path(folder).is_absolute() else folder
        for folder in scenario.robot.package_paths
    ]


def load_scenario(
    filename: str | Path | None = None,
    *,
    data: str | None = None,
    overrides: dict[str, Any] | None = None,
    validate_it: bool = True,
) -> Scenario:
    """Loads a scenario from a YAML file (or a YAML string), applies overrides and checks it.

    ``filename`` is a file, or the name of a bundled scenario (``"fig3_proposed_sat_fault"``,
    :func:`satfault_drake.files.bundled_names`).

    ``overrides`` maps dotted field paths (``"actuator.u_max"``) to values, merged on top of the
    file as ``satfault run --set`` does; numpy numbers and arrays count as the Python numbers
    and lists they hold.

    Args:
        filename: The scenario file (str or pathlib.Path), or a bundled scenario's name.
        data: The scenario as YAML text, instead of ``filename``.
        overrides: Dotted field paths (``"actuator.u_max[1]"``) and their values.
        validate_it: Whether to check the fields (:meth:`Scenario.check`).

    Returns:
        The scenario, its relative paths resolved against the file's folder.

    Raises:
        ScenarioError: On any bad input, one line naming the field or the argument.
    """
    _check_load_arguments(filename, data, overrides, validate_it)
    loaded, base_dir = read_typed_yaml(
        Scenario, filename, data, "scenario", overrides, variants=_law_gains
    )
    scenario = typing.cast(Scenario, loaded)
    _resolve_paths(scenario, base_dir)
    if validate_it:
        scenario.check()
    return scenario


def _check_load_arguments(filename: Any, data: Any, overrides: Any, validate_it: Any) -> None:
    name = "load_scenario"
    check_argument(
        name,
        "filename",
        filename,
        filename is None
        or (isinstance(filename, str | PathLike) and not _NOT_TEXT.search(str(filename))),
        "a scenario file (str or pathlib.Path) or a bundled scenario's name",
        ScenarioError,
    )
    check_argument(
        name, "data", data, data is None or isinstance(data, str), "YAML text (str)", ScenarioError
    )
    if (filename is None) == (data is None):
        given = "both" if filename is not None else "neither"
        raise ScenarioError(f"{name}: give exactly one of filename and data (got {given})")
    check_argument(
        name,
        "overrides",
        overrides,
        overrides is None
        or (isinstance(overrides, Mapping) and all(isinstance(k, str) for k in overrides)),
        "a mapping of dotted field paths to values, e.g. {'duration': 1.0, 'actuator.u_max[1]': "
        "20.0}",
        ScenarioError,
    )
    check_argument(
        name,
        "validate_it",
        validate_it,
        isinstance(validate_it, bool | np.bool_),
        "True or False",
        ScenarioError,
    )


def backend_names() -> tuple[str, ...]:
    """The backends a scenario's ``backend`` may name: the keys of the backends' table
    (:data:`satfault_drake.systems.backends.BACKENDS`)."""
    return tuple(importlib.import_module(BACKENDS_MODULE).BACKENDS)


def resolve_law(name: str, base_dir: Path | None = None) -> Any:
    """The :class:`~satfault_drake.laws.Law` a scenario's ``controller.law`` names: a bundled
    law, or a user's by its import path (``package.module:NAME``, imported from the Python
    path, else from ``base_dir``, the scenario file's folder).

    Raises:
        ScenarioError: the name is neither, or the path does not lead to a Law.
    """
    laws = importlib.import_module(LAWS_MODULE)
    return laws.resolve_law(name, base_dir)


# Every gain a bundled law reads: a scenario may list one its own law does not read (files
# written before each law had its own gains), which is then ignored with a warning.
KNOWN_GAINS = tuple(f.name for f in dc.fields(GainsConfig))
# The attribute of a loaded scenario holding the warnings of its loading (the gains ignored).
_LOAD_WARNINGS = "_load_warnings"


def load_warnings(scenario: Scenario) -> list[str]:
    """The warnings of loading ``scenario`` (a gain its law does not read, ignored)."""
    return list(getattr(scenario, _LOAD_WARNINGS, ()))


def _resolve_annotations(schema: type) -> None:
    """Gives the dataclass's fields their types, not the text ``from __future__ import
    annotations`` leaves there (yaml_load_typed reads a field's type as it is)."""
    if any(isinstance(f.type, str) for f in dc.fields(schema)):
        hints = typing.get_type_hints(schema)
        for f in dc.fields(schema):
            f.type = hints[f.name]


def _law_gains(raw: dict[str, Any], base_dir: Path) -> Any:
    """Takes ``controller.gains`` out of the raw data and reads it into the gains config type
    of the law ``controller.law`` names; returns what sets it on the loaded scenario."""
    controller = raw.get("controller", {})
    if not isinstance(controller, dict):
        return None  # (refused by the schema's check)
    name = controller.get("law", ControllerConfig.law)
    if not isinstance(name, str):
        return None
    ControllerConfig(law=name).check()  # a bundled name or an import path
    law = resolve_law(name, base_dir)
    schema = law.gains
    _resolve_annotations(schema)
    given = controller.pop("gains", None)
    if given is None:
        given = {}
    if not isinstance(given, dict):
        raise ScenarioError(f"controller.gains: expected a mapping, got {excerpt(given)}")
    own = [f.name for f in dc.fields(schema)]
    ignored = [k for k in given if k not in own and k in KNOWN_GAINS]
    kept = {k: v for k, v in given.items() if k not in ignored}
    _check_raw(kept, schema, "controller.gains")
    try:
        gains = yaml_load_typed(schema=schema, data=yaml.safe_dump(kept), defaults=schema())  # type: ignore[no-untyped-call]
    except Exception as e:
        raise ScenarioError(f"controller.gains: {str(e).splitlines()[0]}") from None
    notes = [f"controller.gains.{k}: law {name} does not read it (ignored)" for k in ignored]

    def apply(scenario: Scenario) -> None:
        scenario.controller.gains = gains
        setattr(scenario, _LOAD_WARNINGS, notes)

    return apply


def read_typed_yaml(
    schema: type,
    filename: str | Path | None,
    data: str | None,
    kind: str,
    overrides: dict[str, Any] | None = None,
    variants: Any = None,
) -> tuple[Any, Path]:
    """A YAML file (or text) read into the dataclass ``schema``, and the folder it is in.

    Shared by the scenario and the sweep files: ``overrides`` (dotted paths) merge on top,
    every error is a one-line :class:`ScenarioError` naming the file or the field's path, and
    ``yaml_load_typed`` fills the dataclasses (unknown keys refused). ``kind`` names the file
    in the messages. ``variants(raw, base_dir)``, when given, takes out of the raw data the
    parts whose type another field chooses (a law's gains) and returns what sets them on the
    loaded object (or None).
    """
    if (filename is None) == (data is None):
        raise ValueError("give exactly one of filename or data")
    label = str(filename) if filename is not None else kind
    if filename is not None:
        try:
            found = scenario_file(filename)
        except OSError as e:  # a name too long, a folder that cannot be searched...
            raise ScenarioError(f"{one_line(label, 200)}: cannot be read ({e.strerror})") from None
        if found is None:
            names = ", ".join(bundled_names("sweep" if kind == "sweep" else ""))
            raise ScenarioError(
                f"{filename}: no such {kind} file, nor a bundled one (bundled: {names})"
            )
        path = found
        text = read_yaml_file(path, label, ScenarioError)  # size, UTF-8, no aliases
        base_dir = path.resolve().parent
    else:
        text, base_dir = typing.cast(str, data), Path.cwd()
        if len(text) > MAX_YAML_BYTES:
            raise ScenarioError(f"{label}: more than {MAX_YAML_BYTES} characters is not allowed")
        refuse_unsafe_yaml(text, label, ScenarioError)
    try:
        raw = parse_yaml(text, label, ScenarioError)  # no key twice, no deep nesting
    except yaml.YAMLError as e:
        first = str(e).splitlines()[0] if str(e) else "not YAML"
        raise ScenarioError(f"{label}: not a YAML file ({one_line(first, 200)})") from None
    if raw is None:
        raise ScenarioError(f"{label}: the file is empty")
    if not isinstance(raw, dict):
        raise ScenarioError(f"{label}: expected a mapping of fields at the top")
    for key, value in (overrides or {}).items():
        _set_dotted(raw, key, plain_value(value, key), schema)
    finish = variants(raw, base_dir) if variants is not None else None
    _check_raw(raw, schema, "")
    try:
        dumped = yaml.safe_dump(raw)
        loaded = yaml_load_typed(schema=schema, data=dumped, defaults=schema())  # type: ignore[no-untyped-call]
    except Exception as e:  # yaml_load_typed's own errors, should _check_raw miss one
        raise ScenarioError(f"{label}: {str(e).splitlines()[0]}") from None
    if finish is not None:
        finish(loaded)
    return loaded, base_dir


# Longest field path an override may name (the schema's are a few tens of characters).
MAX_FIELD_CHARS = 200
_INDEXED = re.compile(r"(?P<path>[^\[\]]+)\[(?P<index>\d+)\]")
_PATH = re.compile(r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*")


def split_field(key: str) -> tuple[str, int | None] | None:
    """``"actuator.u_max[1]"`` as ("actuator.u_max", 1), ``"duration"`` as ("duration", None).

    The field grammar of the override language (:func:`_set_dotted`), for the sweep axes to
    check their fields with; None when ``key`` is not a dotted path of names.
    """
    match = _INDEXED.fullmatch(key.strip())
    path, index = (match["path"], int(match["index"])) if match else (key.strip(), None)
    return (path, index) if _PATH.fullmatch(path) else None


def _set_dotted(raw: dict[str, Any], dotted: str, value: Any, schema: Any = None) -> None:
    """Sets one override in the raw YAML data: the language of ``--set`` and of sweep axes.

    ``a.b`` sets the field; ``a.b[i]`` sets entry i of a list field (the others as the file,
    or the default, gives them); a single number given to a list field of numbers sets every
    entry. ``schema`` (the dataclass the data is for) supplies the defaults and field types.
    """
    if len(dotted) > MAX_FIELD_CHARS:
        raise ScenarioError(
            not_allowed(
                "field", dotted, f"a field path of at most {MAX_FIELD_CHARS} characters, e.g. "
                "actuator.u_max[1]",
            )
        )  # fmt: skip
    match = _INDEXED.fullmatch(dotted)
    path = match["path"] if match else dotted
    keys = path.split(".")
    node, tp = raw, schema
    default: Any = schema() if isinstance(schema, type) else None
    for key in keys[:-1]:
        child = node.get(key)
        if child is None:
            child = node[key] = {}
        if not isinstance(child, dict):
            raise ScenarioError(f"{dotted}: {key} is not a mapping")
        node = child
        tp = _optional_of(_schema_fields(tp).get(key)) if isinstance(tp, type) else None
        default = getattr(default, key, None)
        if default is None and isinstance(tp, type):  # an optional section not in the defaults
            default = tp()
    last = keys[-1]
    field_type = _schema_fields(tp).get(last) if isinstance(tp, type) else None
    is_list = typing.get_origin(field_type) is list
    current = node.get(last, getattr(default, last, None))
    if match:
        index = int(match["index"])
        if not is_list or not isinstance(current, list):
            raise ScenarioError(not_allowed(dotted, value, f"{path} is not a list field"))
        if index >= len(current):
            raise ScenarioError(
                not_allowed(
                    dotted, value, f"{path} has {len(current)} entries (0 to {len(current) - 1})"
                )
            )
        entries = list(current)
        entries[index] = value
        node[last] = entries
    elif (
        is_list
        and isinstance(current, list)
        and isinstance(value, int | float)
        and not isinstance(value, bool)
        and typing.get_args(field_type)[0] in (float, int)
    ):
        node[last] = [value] * len(current)  # one number for every entry
    else:
        dropped = [
            k
            for k in (current if isinstance(current, dict) and last in node else {})
            if not isinstance(value, dict) or k not in value
        ]
        if dropped and (field_type is None or _schema_fields(field_type)):
            raise ScenarioError(
                not_allowed(
                    dotted,
                    value,
                    f"it would drop {', '.join(f'{path}.{k}' for k in dropped[:4])}"
                    f"{' ...' if len(dropped) > 4 else ''} set by the file; set fields one by "
                    f"one ({path}.FIELD=VALUE)",
                )
            )
        node[last] = value


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as YAML, every field written out; loading it gives the same scenario.

    The law's gains are written as their own config type gives them (``controller.gains``
    holds the law's own gains, whatever its type).
    """
    gains = scenario.controller.gains
    if type(gains) is GainsConfig:
        return str(yaml_dump_typed(scenario))  # type: ignore[no-untyped-call]
    controller = dc.replace(scenario.controller, gains=GainsConfig())
    plain = yaml.safe_load(yaml_dump_typed(dc.replace(scenario, controller=controller)))  # type: ignore[no-untyped-call]
    plain["controller"]["gains"] = yaml.safe_load(yaml_dump_typed(gains))  # type: ignore[no-untyped-call]
    return str(yaml_dump(plain))  # type: ignore[no-untyped-call]
