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
import importlib.resources
import math
import re
import typing
from pathlib import Path
from typing import Any

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from satfault_drake.files import (
    MAX_YAML_BYTES,
    BadInput,
    bundled_names,
    excerpt,
    not_allowed,
    one_line,
    parse_yaml,
    read_yaml_file,
    refuse_aliases,
    scenario_file,
)

LAWS = ("ideal", "aux", "proposed")
QR_DDOT_FORMS = ("exact", "paper")
SIGN_FUNCTIONS = ("sgn", "tanh")
TIME_MODELS = ("continuous", "sampled")
BACKENDS = ("symbolic", "python", "fused", "compiled", "fastest")
# The backends that fuse the controller's blocks into one system (systems/fused.py).
FUSED_BACKENDS = ("fused", "compiled")
# At most this many logged samples (duration / log_period): the log is held in memory.
MAX_LOG_SAMPLES = 10_000_000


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


def _require(ok: bool, field: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ScenarioError(not_allowed(field, value, allowed))


def _finite(field: str, value: list[float]) -> None:
    _require(all(math.isfinite(x) for x in value), field, value, "finite numbers")


def _positive(field: str, value: list[float]) -> None:
    _require(
        all(math.isfinite(x) and x > 0 for x in value),
        field,
        value,
        "every entry must be finite and > 0 (a positive-definite diagonal gain)",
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

    def check(self, path: str = "robot") -> None:
        _one_of(f"{path}.regressor", self.regressor, REGRESSORS)
        _require(
            self.plant_time_step >= 0 and math.isfinite(self.plant_time_step),
            f"{path}.plant_time_step",
            self.plant_time_step,
            "must be 0 (continuous) or a positive period [s]",
        )
        axes = self.task_axes
        _require(
            len(axes) > 0 and all(a in (0, 1, 2) for a in axes),
            f"{path}.task_axes",
            axes,
            "entries must be world axes 0, 1 or 2",
        )
        _require(len(set(axes)) == len(axes), f"{path}.task_axes", axes, "no repeats")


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

    def check(self, path: str = "trajectory") -> None:
        for name in self.SIZES:
            _finite(f"{path}.{name}", getattr(self, name))
        for k, harmonic in enumerate(self.harmonics):
            for name in HarmonicConfig.SIZES:
                _finite(f"{path}.harmonics[{k}].{name}", getattr(harmonic, name))

    def check_sizes(self, path: str, sizes: Sizes) -> None:
        _check_sizes(self, path, self.SIZES, sizes)
        for k, harmonic in enumerate(self.harmonics):
            _check_sizes(harmonic, f"{path}.harmonics[{k}]", HarmonicConfig.SIZES, sizes)


@dc.dataclass
class GainsConfig:
    """Gains, each the diagonal of its matrix (the paper's gains are diagonal)."""

    # K_s, per joint, in (2), (6), (17); condition (20) asks K_s > I.
    K_s: list[float] = dc.field(default_factory=lambda: [5.0, 5.0])
    # K_J, per task axis, in the term J^T K_J J s.
    K_J: list[float] = dc.field(default_factory=lambda: [2.0, 2.0])
    # K_P, per joint: weight of xi in (6) and (17).
    K_P: list[float] = dc.field(default_factory=lambda: [1.0, 1.0])
    # K_xi, per joint: decay of the filters (5) and (15); condition (21) asks K_xi > (I + K_P^2)/2.
    K_xi: list[float] = dc.field(default_factory=lambda: [3.0, 3.0])
    # lambda, per task axis, in q̇r = J⁺(Ẋ^d − λ e).
    lam: list[float] = dc.field(default_factory=lambda: [20.0, 20.0])
    # Gamma, per parameter: adaptation gain of Θ̂ in (2) and (19).
    Gamma: list[float] = dc.field(default_factory=lambda: [10.0, 10.0, 10.0, 10.0])
    # Gamma_delta, per joint: adaptation gain of δ̂ in (18).
    Gamma_delta: list[float] = dc.field(default_factory=lambda: [1.0, 1.0])
    # K: gating exponent of the Θ̂ law (19), exp(-K ||xi||) (PAPER.md 4.2).
    K: float = 100.0
    # K_delta: gating exponent of the δ̂ law (18), exp(-K_delta ||xi||).
    K_delta: float = 100.0

    # The diagonal gains: each list's size, each entry finite and > 0.
    SIZES = {
        "K_s": "n", "K_J": "p", "K_P": "n", "K_xi": "n", "lam": "p", "Gamma": "w",
        "Gamma_delta": "n",
    }  # fmt: skip

    def check(self, path: str = "controller.gains") -> None:
        for name in self.SIZES:
            _positive(f"{path}.{name}", getattr(self, name))
        for name in ("K", "K_delta"):
            value = getattr(self, name)
            _require(
                math.isfinite(value) and value >= 0,
                f"{path}.{name}",
                value,
                "must be finite and >= 0",
            )

    def check_sizes(self, path: str, sizes: Sizes) -> None:
        _check_sizes(self, path, self.SIZES, sizes)


@dc.dataclass
class ControllerConfig:
    # `ideal` = law (2); `aux` = filter (5) with law (6); `proposed` = (15)-(21).
    law: str = "proposed"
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
        _one_of(f"{path}.law", self.law, LAWS)
        _one_of(f"{path}.qr_ddot", self.qr_ddot, QR_DDOT_FORMS)
        _one_of(f"{path}.sign_function", self.sign_function, SIGN_FUNCTIONS)
        self.gains.check(f"{path}.gains")
        _require(
            0 < self.delta_hat_max < 1,
            f"{path}.delta_hat_max",
            self.delta_hat_max,
            "must be in (0, 1)",
        )
        _require(self.nu > 0 and math.isfinite(self.nu), f"{path}.nu", self.nu, "must be > 0")
        _require(
            math.isfinite(self.damping) and self.damping >= 0,
            f"{path}.damping",
            self.damping,
            "must be finite and >= 0 [m]",
        )
        _require(
            self.tanh_epsilon > 0 and math.isfinite(self.tanh_epsilon),
            f"{path}.tanh_epsilon",
            self.tanh_epsilon,
            "must be > 0",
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
            all(u > 0 for u in self.u_max),
            f"{path}.u_max",
            self.u_max,
            "every limit must be > 0 (.inf for no saturation)",
        )
        _require(all(0 <= d < 1 for d in self.delta), f"{path}.delta", self.delta, "each in [0, 1)")
        _require(
            math.isfinite(self.fault_onset) and self.fault_onset >= 0,
            f"{path}.fault_onset",
            self.fault_onset,
            "must be finite and >= 0 [s]",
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
            self.period > 0 and math.isfinite(self.period),
            f"{path}.period",
            self.period,
            "must be > 0 [s]",
        )


# --------------------------------------------------------------------------------------------
# The device's effects (systems/sensing.py, joint_friction.py, actuation.py): each section is
# optional, and a scenario without it runs the loop exactly as without the effect's block.

VELOCITY_ESTIMATES = ("difference", "exact")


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
            all(math.isfinite(c) and c >= 0 for c in self.counts_per_revolution),
            f"{path}.counts_per_revolution",
            self.counts_per_revolution,
            "each finite and >= 0 (0: exact positions)",
        )
        _one_of(f"{path}.velocity", self.velocity, VELOCITY_ESTIMATES)
        _require(
            self.cutoff_hz > 0 and not math.isnan(self.cutoff_hz),
            f"{path}.cutoff_hz",
            self.cutoff_hz,
            "must be > 0 [Hz] (.inf: no filter)",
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
                all(math.isfinite(c) and c >= 0 for c in value),
                f"{path}.{name}",
                value,
                "each finite and >= 0",
            )
        _require(
            math.isfinite(self.velocity_scale) and self.velocity_scale > 0,
            f"{path}.velocity_scale",
            self.velocity_scale,
            "must be finite and > 0 [rad/s]",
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
        _require(self.stall_steps >= 1, f"{path}.stall_steps", self.stall_steps, "must be >= 1")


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
        _one_of("backend", self.backend, BACKENDS)
        self.time_model.check("time_model")
        _require(
            math.isfinite(self.duration) and self.duration > 0,
            "duration",
            self.duration,
            "must be finite and > 0 [s]",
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
        # (a run starts at t = 0: the log, the trajectory and the fault onset count from it)
        _require(s.start_time == 0, "simulator.start_time", s.start_time, "must be 0 [s]")
        self.limits.check("limits")
        self._check_device()
        lim = self.limits
        _require(
            math.isfinite(lim.min_step_size) and 0 <= lim.min_step_size <= s.max_step_size,
            "limits.min_step_size",
            lim.min_step_size,
            f"must be in [0, simulator.max_step_size = {s.max_step_size}] [s]",
        )

    def _check_device(self) -> None:
        """The device's sections: their own fields, and what they need of the others."""
        for name in ("sensing", "friction", "actuation"):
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
                allowed = ", ".join(fields)
                raise ScenarioError(f"{full}: unknown field; allowed here: {allowed}")
            _check_raw(value, fields[key], full)
        return
    origin = typing.get_origin(schema)
    if origin is list:
        if not isinstance(data, list):
            raise ScenarioError(f"{path}: expected {_type_name(schema)}, got {excerpt(data)}")
        (item,) = typing.get_args(schema)
        for i, value in enumerate(data):
            _check_raw(value, item, f"{path}[{i}]")
        return
    ok = {
        float: lambda v: isinstance(v, int | float) and not isinstance(v, bool),
        int: lambda v: isinstance(v, int) and not isinstance(v, bool),
        str: lambda v: isinstance(v, str),
        bool: lambda v: isinstance(v, bool),
    }.get(schema)
    if ok is not None and not ok(data):
        raise ScenarioError(f"{path}: expected {_type_name(schema)}, got {excerpt(data)}")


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
    file as ``satfault run --set`` does. Raises :class:`ScenarioError` on any bad input.
    """
    loaded, base_dir = read_typed_yaml(Scenario, filename, data, "scenario", overrides)
    scenario = typing.cast(Scenario, loaded)
    _resolve_paths(scenario, base_dir)
    if validate_it:
        scenario.check()
    return scenario


def read_typed_yaml(
    schema: type,
    filename: str | Path | None,
    data: str | None,
    kind: str,
    overrides: dict[str, Any] | None = None,
) -> tuple[Any, Path]:
    """A YAML file (or text) read into the dataclass ``schema``, and the folder it is in.

    Shared by the scenario and the sweep files: ``overrides`` (dotted paths) merge on top,
    every error is a one-line :class:`ScenarioError` naming the file or the field's path, and
    ``yaml_load_typed`` fills the dataclasses (unknown keys refused). ``kind`` names the file
    in the messages.
    """
    if (filename is None) == (data is None):
        raise ValueError("give exactly one of filename or data")
    label = str(filename) if filename is not None else kind
    if filename is not None:
        found = scenario_file(filename)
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
        refuse_aliases(text, label, ScenarioError)
    try:
        raw = parse_yaml(text)
    except yaml.YAMLError as e:
        first = str(e).splitlines()[0] if str(e) else "not YAML"
        raise ScenarioError(f"{label}: not a YAML file ({one_line(first, 200)})") from None
    if raw is None:
        raise ScenarioError(f"{label}: the file is empty")
    if not isinstance(raw, dict):
        raise ScenarioError(f"{label}: expected a mapping of fields at the top")
    for key, value in (overrides or {}).items():
        _set_dotted(raw, key, value, schema)
    _check_raw(raw, schema, "")
    try:
        dumped = yaml.safe_dump(raw)
        loaded = yaml_load_typed(schema=schema, data=dumped, defaults=schema())  # type: ignore[no-untyped-call]
    except Exception as e:  # yaml_load_typed's own errors, should _check_raw miss one
        raise ScenarioError(f"{label}: {str(e).splitlines()[0]}") from None
    return loaded, base_dir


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
    """The scenario as YAML, every field written out; loading it gives the same scenario."""
    return str(yaml_dump_typed(scenario))  # type: ignore[no-untyped-call]


def condition_warnings(scenario: Scenario) -> list[str]:
    """The gains that break the paper's sufficient conditions: warnings, not errors.

    Proposed law: (20) K_s > I and (21) K_ξ > ½(I + K_PᵀK_P). Law (6): the conditions the
    prior work states below (12), K_s > I (a lower bound of JᵀK_J J + K_s) and
    K_ξ − ½(I + K_PᵀK_P) ≥ ½I.
    """
    g = scenario.controller.gains
    law = scenario.controller.law
    out = []
    if law in ("proposed", "aux"):
        bad = [i for i, k in enumerate(g.K_s) if not k > 1.0]
        if bad:
            eq = "(20)" if law == "proposed" else "(12)"
            out.append(
                f"controller.gains.K_s: {g.K_s} breaks condition {eq} K_s > I at joint(s) {bad}"
            )
        excess = [kx - 0.5 * (1.0 + kp**2) for kx, kp in zip(g.K_xi, g.K_P, strict=True)]
        if law == "proposed":
            bad, eq = [i for i, d in enumerate(excess) if not d > 0], "(21) K_xi > (I + K_P^2)/2"
        else:
            bad, eq = [i for i, d in enumerate(excess) if not d >= 0.5], "K_xi - (I+K_P^2)/2 >= I/2"
        if bad:
            out.append(
                f"controller.gains.K_xi: {g.K_xi} with K_P = {g.K_P} breaks condition {eq} "
                f"at joint(s) {bad}"
            )
    if law == "proposed":
        cap = scenario.controller.delta_hat_max
        above = [i for i, d in enumerate(scenario.actuator.delta) if d > cap]
        if above:
            out.append(
                f"actuator.delta: {scenario.actuator.delta} exceeds controller.delta_hat_max = "
                f"{cap:g} at joint(s) {above}: the estimate δ̂ is capped below the fault, so the "
                "run may not track (raise controller.delta_hat_max above it, below 1)"
            )
    return out
