"""Identify an arm's parameters Θ from its own log: least squares, filtered momentum or energy.

The regressor of the robot layer, M(q)q̈r + C(q, q̇)q̇r + G(q) = Y(q, q̇, q̇r, q̈r)Θ, is linear in
Θ, and so are the pieces of the arm's energy it yields (:class:`satfault_drake.robot.RobotModel`;
nothing of its math is repeated here):

    G(q) = Y(q, 0, 0, 0) Θ,          M(q) b = [Y(q, 0, 0, b) − Y(q, 0, 0, 0)] Θ.

The power balance of the arm, q̇ᵀτ = d/dt(½ q̇ᵀM q̇) + q̇ᵀG (Ṁ − 2C skew, Property 1),
integrated over a window [t₁, t₂] needs no q̈:

    [½ q̇ᵀ M(q) q̇]_{t₁}^{t₂} + ∫_{t₁}^{t₂} q̇ᵀ G(q) dt = ∫_{t₁}^{t₂} q̇ᵀ τ dt,          (E)

one row φ Θ = y per window, φ = [½ q̇ᵀ(Y(q,0,0,q̇) − Y(q,0,0,0))]_{t₁}^{t₂} + ∫ dqᵀ Y(q,0,0,0),
y = ∫ dqᵀ τ. The two integrals are taken along the logged path in q (sums over dq =
q_{k+1} − q_k, so they use positions only, no velocity); q̇ enters only at the window's ends.
τ is the log's ``tau_applied`` (the torque the arm received); ∫ dqᵀ τ is exact for a torque
held constant between samples (a sampled controller: ``torque_sample`` says which sample held),
a trapezoid for a smooth one, and ∫ dqᵀ G a trapezoid. The windows are consecutive and
do not overlap (``window`` seconds each, :data:`DEFAULT_WINDOW`).

The filtered-momentum form (``method="momentum"``) is the alternative: with p = M(q)q̇,
τ = ṗ − Cᵀ(q, q̇)q̇ + G(q) (Ṁ = C + Cᵀ), and the first-order filter F = λ/(s + λ) applied to
both sides, F[ṗ] = λ(p − F[p] − p(0)e^{−λt}) needs no q̈; n rows per sample:

    λ(p − F[p] − p(0)e^{−λt}) + F[G − Cᵀq̇] = F[τ],                                 (F)

with (Cᵀq̇)_i = q̇ᵀ[Y(q, q̇, e_i, 0) − Y(q, 0, 0, 0)]Θ. It is the default: on the exciting
trajectories of diagrams/ it is as accurate as (E) without noise and about ten times more
accurate with quantized encoders (README, "Identify an arm's parameters from its own log",
gives the measured comparison); its scaled Φ is also better conditioned (28 against 69 on the
Touch).

Least squares: Θ̂ = argmin ‖ΦΘ − y‖, solved on the column-scaled Φ (each column divided by its
norm); ``condition`` is the condition number σ_max/σ_min of that scaled Φ. σ² = ‖Φ Θ̂ − y‖² /
(rows − w), cov Θ̂ = σ² (ΦᵀΦ)⁻¹, ``theta_std`` its diagonal's square root, and the 95 %
interval Θ̂ ± t_{0.975, dof} · std (Student's t, dof = rows − w). These assume independent row
errors, as in (E): the windows share no samples (two neighbours share only the velocity at their
common end). The rows of (F) are filtered, so their errors are correlated over the filter's
memory: for (F) the covariance is Newey–West's (ΦᵀΦ)⁻¹ S (ΦᵀΦ)⁻¹, S summing the products of
Φᵀr over lags up to 3/λ (plus the velocity fit's width) with Bartlett weights, and dof counts
the independent stretches of that length.

q̇ is the log's ``v`` (``velocity="log"``: the simulated velocity, or the device's own estimate)
or, with ``velocity="positions"``, the slope of a zero-phase local quadratic fit of the logged q
over ±``smooth`` s (offline; a causal filtered estimate lags, and the lag biases Θ̂). The
noise of that estimate enters Φ itself (q̇ in M q̇ and Cᵀq̇, quadratically), which biases Θ̂
in a way the residual does not show: ``theta_std`` then adds, in quadrature, the change of Θ̂
when the fit's half-width doubles (``velocity_fit_sensitivity``).
A log whose scaled Φ has a condition above :data:`MAX_CONDITION`, or is rank deficient (a
constant pose gives Φ = 0), is refused: some parameter is not excited.

What the log cannot resolve is left out by default (:func:`unresolved_stretches`): the
sample intervals where the logged q and v disagree (a transient faster than the log period, a
filtered v), where a smooth τ changes faster than the log period, or where τ is at its limit.
(F) starts its filters again after each excluded stretch, (E) keeps only the windows inside
the kept ones. A fit is refused (:class:`IdentifyRefused`) when more than
:data:`MAX_EXCLUDED` of the log is excluded, when its relative residual ‖ΦΘ̂ − y‖/‖y‖
exceeds :data:`MAX_RESIDUAL`, or when its arithmetic is not finite.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import satfault_drake.files as files

if TYPE_CHECKING:  # the schema imports Drake: the command line builds its parser without it
    from satfault_drake.scenario import Scenario

# The identification's methods: (E) the energy balance over windows, (F) filtered momentum.
METHODS = ("energy", "momentum")
# Where q̇ comes from: the log's ``v`` (the velocity or the device's estimate of it), or
# a local quadratic fit of the logged q (zero phase, offline: --smooth).
VELOCITY_SOURCES = ("log", "positions")
# How a logged torque sample stands for τ between samples: `trapezoid`, τ smooth (linear
# between samples); `end`, τ held constant over each interval and logged at its end (τ_{k+1}
# acted on [t_k, t_{k+1}): Drake's logger samples a zero-order hold before the hold's update at
# the same time); `start`, held and logged at its start (τ_k on [t_k, t_{k+1})). `auto`: `end`
# for a scenario whose controller is sampled at the log's period, `trapezoid` otherwise.
TORQUE_SAMPLES = ("auto", "trapezoid", "end", "start")
# Half-width of the local fit of --velocity positions [s].
DEFAULT_SMOOTH = 0.02
# Length of each window of (E) [s].
DEFAULT_WINDOW = 0.25
# λ of the filter λ/(s + λ) of (F) [1/s].
DEFAULT_LAMBDA = 10.0
# Largest condition number of the column-scaled data matrix accepted. Above it some parameter
# combination is excited ~1/MAX_CONDITION as much as the best one, and a relative error of the
# data of ε becomes up to MAX_CONDITION·ε on it. The exciting trajectories of diagrams/ give
# 2–70 (README), a constant pose infinity.
MAX_CONDITION = 1.0e3
# σ_min/σ_max below this counts as rank deficient, whatever the threshold above.
RANK_TOL = 1.0e-10
# The signals a log must hold.
REQUIRED_SIGNALS = ("t", "q", "v", "tau_applied")
# What is left out of the fit by default (``exclude="auto"``): the stretches the log cannot
# resolve (:func:`unresolved_stretches`); ``"none"`` keeps every sample from --start on.
EXCLUDE_MODES = ("auto", "none")
# Largest estimated error of the trapezoid over one sample interval, relative to the log's
# typical step (of q for the motion, of h·τ for the torque), for the interval to count as
# resolved. A smooth signal of angular frequency ω sampled every h leaves a relative error of
# about (ωh)²/12: 1 % is ω up to about 1/(3h), a sixth of the Nyquist rate. The exciting
# runs of diagrams/ stay under 1e-4 outside their first 0.3 s; a start-up transient that
# changes the torque by 10³ N·m within a log period reaches 1–100.
RESOLUTION_TOL = 1.0e-2
# A kept stretch between two excluded ones shorter than this many sample intervals is
# excluded too: inside a transient the checks can pass by chance on an interval or two.
MIN_SEGMENT = 10
# Largest fraction of the log's duration that may be excluded. A transient, or a saturated
# stretch, is a part of a log; a check failing over most of it says the signal itself is not
# what the fit needs (a filtered, lagging v: 80 % excluded for a 20 Hz low-pass at 100 Hz,
# and what is left, the slow stretches, biases Θ̂), or that the motion is not one to identify
# from (mostly saturated).
MAX_EXCLUDED = 0.5
# Largest relative residual ‖ΦΘ̂ − y‖/‖y‖ of an accepted fit: the fit then leaves at most
# 0.25 % of the rows' energy unexplained; what it does not explain and that correlates with Φ
# biases Θ̂ by up to ``condition`` times that part. The exciting runs of diagrams/ give below
# 3e-4 noise-free and below 7e-3 with the Touch's encoders (tests/test_identify.py), ten times
# under this; an unmodelled joint friction of a tenth of the torque 0.13, an unresolved
# start-up transient 0.8 to 0.95.
MAX_RESIDUAL = 0.05
# Which sample of a saturated torque counts as at its limit (relative tolerance on |τ| = ū).
SATURATION_RTOL = 1.0e-9


class IdentifyError(files.BadInput):
    """A log that cannot be identified from; the message is one line naming the path or field."""


class IdentifyRefused(IdentifyError):  # noqa: N818 (a refusal, as BadInput names a kind)
    """A fit whose result the log does not support (``satfault identify`` exits 3): one line
    saying why and what to try."""


@dataclass
class Identification:
    """The estimate and its statistics (:meth:`as_dict`: the JSON ``satfault identify`` writes)."""

    theta: np.ndarray
    theta_std: np.ndarray
    ci95_low: np.ndarray
    ci95_high: np.ndarray
    condition: float
    rows: int
    residual_rms: float
    method: str
    names: list[str]
    theta_true: np.ndarray | None
    info: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "method": self.method,
            "names": self.names,
            "theta": self.theta.tolist(),
            "theta_std": self.theta_std.tolist(),
            "ci95_low": self.ci95_low.tolist(),
            "ci95_high": self.ci95_high.tolist(),
            "condition": self.condition,
            "rows": self.rows,
            "residual_rms": self.residual_rms,
        }
        if self.theta_true is not None:
            out["theta_true"] = self.theta_true.tolist()
            scale = float(np.abs(self.theta_true).max())
            out["error_relative_to_max_theta_true"] = (
                np.abs(self.theta - self.theta_true) / scale
            ).tolist()
        out.update(self.info)
        return out


# --------------------------------------------------------------------------------------------
# Reading a run.


def read_log(path: Path, n: int | None = None) -> dict[str, np.ndarray]:
    """The signals of a log.npz needed here, checked: one-line errors name the file."""
    if not path.is_file():
        raise IdentifyError(f"{path}: no such log file")
    try:
        raw = files.read_log(path)  # the package's one log reader
    except files.RunFolderError as e:
        raise IdentifyError(str(e)) from None
    missing = [k for k in REQUIRED_SIGNALS if k not in raw]
    if missing:
        raise IdentifyError(f"{path}: missing signal(s) {', '.join(missing)}")
    log = {k: np.asarray(raw[k], dtype=float) for k in REQUIRED_SIGNALS}
    t = log["t"]
    if t.ndim != 1 or t.size < 3:
        raise IdentifyError(f"{path}: t has shape {t.shape}; expected (N,) with N >= 3 samples")
    width = n if n is not None else log["q"].shape[-1] if log["q"].ndim == 2 else -1
    for name in ("q", "v", "tau_applied"):
        shape = log[name].shape
        if shape != (t.size, width):
            raise IdentifyError(
                f"{path}: {name} has shape {shape}; expected ({t.size}, {width}) "
                f"(one row per sample of t, one column per joint of the scenario's arm)"
            )
    for name, value in log.items():
        if not np.all(np.isfinite(value)):
            raise IdentifyError(f"{path}: {name} has non-finite entries")
    if not np.all(np.diff(t) > 0):
        raise IdentifyError(f"{path}: t is not strictly increasing")
    return log


def read_run(run_dir: str | Path, scenario_file: str | Path | None = None) -> tuple[Path, Scenario]:
    """(log file, scenario) of a run folder (log.npz and scenario.yaml), or of a log file.

    ``scenario_file`` gives the scenario when the folder has none (a log recorded on a real
    arm) or ``run_dir`` is the .npz itself.
    """
    from satfault_drake.scenario import load_scenario

    run = Path(run_dir)
    if run.is_dir():
        log_path = run / "log.npz"
        if not log_path.is_file():
            raise IdentifyError(f"{run}: no log.npz in this folder (not a run folder)")
        scenario_path = Path(scenario_file) if scenario_file else run / "scenario.yaml"
    elif run.is_file():
        log_path = run
        if scenario_file is None:
            raise IdentifyError(
                f"{run}: a log file needs its scenario: --scenario FILE (or give the run folder)"
            )
        scenario_path = Path(scenario_file)
    else:
        raise IdentifyError(f"{run}: no such run folder or log file")
    if not scenario_path.is_file():
        raise IdentifyError(f"{scenario_path}: no such scenario file")
    scenario = load_scenario(scenario_path)
    return log_path, scenario


# --------------------------------------------------------------------------------------------
# The rows.


def velocity_from_positions(t: np.ndarray, q: np.ndarray, smooth: float, label: str) -> np.ndarray:
    """q̇ from the logged q, zero phase (offline): the slope of a local quadratic least-squares
    fit over ±``smooth`` seconds (Savitzky–Golay); central differences when that is under 2
    samples. Needs uniformly spaced samples."""
    from scipy.signal import savgol_filter

    h = np.diff(t)
    dt = float(np.median(h))
    if np.abs(h - dt).max() > 1e-6 * dt:
        raise IdentifyError(
            f"{label}: t is not uniformly spaced (steps {h.min():.3g} to {h.max():.3g} s); "
            "--velocity positions needs a fixed sample period (or use --velocity log)"
        )
    half = int(round(smooth / dt))
    if half < 2 or 2 * half + 1 > t.size:
        return np.gradient(q, t, axis=0, edge_order=2)
    return savgol_filter(q, 2 * half + 1, 2, deriv=1, delta=dt, axis=0, mode="interp")


def _gravity_and_momentum(robot: Any, q: np.ndarray, v: np.ndarray) -> tuple:
    """Per sample: Y(q,0,0,0) (N,n,w) and Y(q,0,0,v) − Y(q,0,0,0) (N,n,w), i.e. G and M v rows."""
    zero = np.zeros(q.shape[1])
    G = np.array([robot.Y(qk, zero, zero, zero) for qk in q])
    Mv = np.array([robot.Y(qk, zero, zero, vk) for qk, vk in zip(q, v, strict=True)]) - G
    return G, Mv


def window_edges(t: np.ndarray, window: float) -> np.ndarray:
    """Sample indices of consecutive windows of ``window`` seconds (a short last one dropped)."""
    count = int(math.floor((t[-1] - t[0]) / window + 1e-9))
    targets = t[0] + window * np.arange(count + 1)
    return np.unique(np.searchsorted(t, targets - 1e-9 * window))


def held_torque(tau: np.ndarray, torque_sample: str) -> np.ndarray:
    """τ on each interval [t_k, t_{k+1}] (N−1 rows) as ``torque_sample`` (not auto) reads it."""
    if torque_sample == "end":
        return tau[1:]
    if torque_sample == "start":
        return tau[:-1]
    return 0.5 * (tau[1:] + tau[:-1])


def resolve_torque_sample(scenario: Scenario, t: np.ndarray, torque_sample: str) -> str:
    """``auto``: `end` when the controller is sampled at the log's period, else `trapezoid`."""
    if torque_sample != "auto":
        return torque_sample
    tm = scenario.time_model
    dt = float(np.median(np.diff(t)))
    if tm.kind == "sampled" and abs(dt - tm.period) <= 1e-6 * tm.period:
        return "end"
    return "trapezoid"


def energy_rows(
    robot: Any,
    t: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    window: float,
    torque_sample: str = "trapezoid",
) -> dict[str, np.ndarray]:
    """Rows of (E): Φ (windows × w), y, and the per-sample pieces (for cross-checks).

    ``kinetic[k]`` Θ = ½ q̇ᵀ M q̇ at sample k; ``gravity_work[k]`` Θ = the trapezoid of
    ∫ dqᵀ G over [t_k, t_{k+1}]; ``work[k]`` = ∫ dqᵀ τ there (τ as :func:`held_torque`).
    """
    G, Mv = _gravity_and_momentum(robot, q, v)
    kinetic = 0.5 * np.einsum("ki,kij->kj", v, Mv)
    dq = np.diff(q, axis=0)
    gravity_work = np.einsum("ki,kij->kj", dq, 0.5 * (G[1:] + G[:-1]))
    work = np.einsum("ki,ki->k", dq, held_torque(tau, torque_sample))
    edges = window_edges(t, window)
    cum_g = np.vstack([np.zeros(G.shape[2]), np.cumsum(gravity_work, axis=0)])
    cum_w = np.concatenate([[0.0], np.cumsum(work)])
    a, b = edges[:-1], edges[1:]
    Phi = kinetic[b] - kinetic[a] + cum_g[b] - cum_g[a]
    y = cum_w[b] - cum_w[a]
    return dict(Phi=Phi, y=y, kinetic=kinetic, gravity_work=gravity_work, work=work, edges=edges)


def _first_order_filter(
    t: np.ndarray, x: np.ndarray, lam: float, torque_sample: str = "trapezoid"
) -> np.ndarray:
    """F[x] = λ/(s + λ) x from F[x](t₀) = 0: z_k = a z_{k−1} + (1 − a) x̄_k, a = e^{−λ h_k},
    x̄_k the value on [t_{k−1}, t_k] (:func:`held_torque`; exact for a held x)."""
    from scipy.signal import lfilter

    z = np.zeros_like(x)
    h = np.diff(t)
    a = np.exp(-lam * h)
    xbar = held_torque(x, torque_sample)
    dt = float(np.median(h))
    if np.abs(h - dt).max() <= 1e-9 * dt:  # uniform samples: one linear filter call
        a0 = float(np.exp(-lam * dt))
        z[1:] = lfilter([1.0 - a0], [1.0, -a0], xbar, axis=0)
        return z
    for k in range(1, len(t)):
        z[k] = a[k - 1] * z[k - 1] + (1.0 - a[k - 1]) * xbar[k - 1]
    return z


def momentum_rows(
    robot: Any,
    t: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    lam: float,
    torque_sample: str = "trapezoid",
) -> dict[str, np.ndarray]:
    """Rows of (F): Φ (N·n × w) and y, n rows per sample."""
    n = q.shape[1]
    G, p = _gravity_and_momentum(robot, q, v)
    eye = np.eye(n)
    zero = np.zeros(n)
    # (Cᵀ q̇)_i = q̇ᵀ (Y(q, q̇, e_i, 0) − G_Y): C(q, q̇) b = Y(q, q̇, b, 0) − G.
    CTv = np.array(
        [
            [vk @ (robot.Y(qk, vk, eye[i], zero) - Gk) for i in range(n)]
            for qk, vk, Gk in zip(q, v, G, strict=True)
        ]
    )
    decay = np.exp(-lam * (t - t[0]))[:, None, None]
    Phi = lam * (p - _first_order_filter(t, p, lam) - decay * p[0]) + _first_order_filter(
        t, G - CTv, lam
    )
    y = _first_order_filter(t, tau, lam, torque_sample)
    return dict(Phi=Phi.reshape(-1, Phi.shape[2]), y=y.reshape(-1), per_sample=n)


# --------------------------------------------------------------------------------------------
# What the log cannot resolve.


@dataclass
class Stretch:
    """Consecutive sample intervals left out of the fit, [t_from, t_to], and why."""

    t_from: float
    t_to: float
    reasons: list[str]

    def as_dict(self) -> dict[str, Any]:
        return {"t_from": self.t_from, "t_to": self.t_to, "reasons": self.reasons}

    def describe(self) -> str:
        return f"{self.t_from:.4g}-{self.t_to:.4g} s ({', '.join(self.reasons)})"


# The reasons an interval is left out, as :attr:`Stretch.reasons` names them.
REASON_MOTION = "q and v disagree between samples"
REASON_TORQUE = "torque changes faster than the log period"
REASON_SATURATED = "torque at its limit"
REASON_SHORT = f"fewer than {MIN_SEGMENT} intervals between excluded stretches"


def _column_scales(x: np.ndarray) -> np.ndarray:
    """Each column's RMS, floored at 1e-3 of the largest (a joint that barely moves or acts)."""
    rms = np.sqrt(np.mean(x**2, axis=0))
    top = float(rms.max()) if rms.size else 0.0
    return np.maximum(rms, 1e-3 * top) if top > 0 else np.ones_like(rms)


def saturated_samples(tau: np.ndarray, u_max: Any = None) -> np.ndarray:
    """Samples (N,) where some joint's |τ| sits at a limit: the scenario's finite ``u_max``,
    or a level the log holds exactly on three samples or more at its own largest |τ| while
    taking other values elsewhere (a clip of the device's that the scenario does not state; a
    constant torque is no clip).

    Args:
        tau: the applied torques (N, n).
        u_max: the actuator's limits (n), .inf for none; or None.

    Returns:
        A boolean (N,): True where some joint is at its limit.
    """
    mag = np.abs(tau)
    at = np.zeros(tau.shape, dtype=bool)
    if u_max is not None and len(u_max) == tau.shape[1]:
        limit = np.asarray(u_max, dtype=float)
        finite = np.isfinite(limit)
        at[:, finite] |= mag[:, finite] >= limit[finite] * (1.0 - SATURATION_RTOL)
    top = mag.max(axis=0)
    level = (mag >= top * (1.0 - SATURATION_RTOL)) & (top > 0)
    held = (level.sum(axis=0) >= 3) & (np.ptp(mag, axis=0) > 0)
    at[:, held] |= level[:, held]
    return at.any(axis=1)


def unresolved_stretches(
    t: np.ndarray,
    q: np.ndarray,
    v: np.ndarray | None,
    tau: np.ndarray,
    torque_sample: str,
    u_max: Any = None,
) -> tuple[list[tuple[int, int]], list[Stretch]]:
    """The stretches of the log it resolves (kept) and those it does not (excluded).

    A sample interval [t_k, t_{k+1}] is excluded when (:data:`RESOLUTION_TOL`):

    - the motion is not resolved: |q_{k+1} − q_k − h(v_k + v_{k+1})/2| exceeds the tolerance
      times the joint's RMS step (only for the log's own ``v``: a transient faster than the
      log period, or a filtered, lagging v);
    - the torque is not resolved (a smooth τ, ``torque_sample`` trapezoid, only):
      |τ_{k+1} − 2τ_k + τ_{k−1}|/12, the trapezoid's error estimate, exceeds the tolerance
      times the joint's RMS τ at either end;
    - the torque is at its limit at either end (:func:`saturated_samples`);
    - it lies in a kept run of fewer than :data:`MIN_SEGMENT` intervals between two excluded
      ones.

    Args:
        t: the sample times (N,), strictly increasing.
        q: the positions (N, n).
        v: the velocities (N, n) the fit uses when they are the log's own, else None.
        tau: the applied torques (N, n).
        torque_sample: how τ stands between samples (:data:`TORQUE_SAMPLES`, not auto).
        u_max: the actuator's limits (n), or None.

    Returns:
        (kept, excluded): kept as (first, last) sample indices of each resolved stretch, in
        order; excluded as :class:`Stretch` es, in order.
    """
    intervals = t.size - 1
    why = [set() for _ in range(intervals)]
    if v is not None:
        dq = np.diff(q, axis=0)
        gap = np.abs(dq - 0.5 * (v[1:] + v[:-1]) * np.diff(t)[:, None]) / _column_scales(dq)
        for k in np.flatnonzero(gap.max(axis=1) > RESOLUTION_TOL):
            why[k].add(REASON_MOTION)
    if torque_sample == "trapezoid" and t.size >= 3:
        curvature = np.abs(tau[2:] - 2.0 * tau[1:-1] + tau[:-2]) / 12.0 / _column_scales(tau)
        for k in np.flatnonzero(curvature.max(axis=1) > RESOLUTION_TOL) + 1:
            why[k - 1].add(REASON_TORQUE)
            why[k].add(REASON_TORQUE)
    for k in np.flatnonzero(saturated_samples(tau, u_max)):
        for i in (k - 1, k):
            if 0 <= i < intervals:
                why[i].add(REASON_SATURATED)
    good = np.array([not w for w in why], dtype=bool)
    runs = _runs(good)
    for a, b in runs:  # a short kept run between excluded ones (or at an end) goes too
        if b - a < MIN_SEGMENT and not (a == 0 and b == intervals):
            for i in range(a, b):
                why[i].add(REASON_SHORT)
            good[a:b] = False
    kept = [(a, b) for a, b in _runs(good)]  # intervals a..b−1 = samples a..b
    excluded = []
    for a, b in _runs(~good):
        reasons = set().union(*why[a:b])
        order = (REASON_MOTION, REASON_TORQUE, REASON_SATURATED, REASON_SHORT)
        excluded.append(Stretch(float(t[a]), float(t[b]), [r for r in order if r in reasons]))
    return kept, excluded


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The runs of True in ``mask`` as half-open index ranges [a, b)."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    change = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b)) for a, b in zip(change[::2], change[1::2], strict=True)]


# --------------------------------------------------------------------------------------------
# The estimate.


def scaled_condition(Phi: np.ndarray) -> tuple[float, np.ndarray]:
    """cond of Φ with each column scaled to unit norm (inf if a column is zero), and the scales."""
    norms = np.linalg.norm(Phi, axis=0)
    if not np.all(norms > 0):
        return math.inf, norms
    sv = np.linalg.svd(Phi / norms, compute_uv=False)
    if sv[-1] <= RANK_TOL * sv[0]:
        return math.inf, norms
    return float(sv[0] / sv[-1]), norms


def _newey_west(scaled: np.ndarray, residual: np.ndarray, per_sample: int, lag: int) -> np.ndarray:
    """Σ_l (1 − |l|/(L+1)) Σ_k g_k g_{k+l}ᵀ, g_k = Φ_kᵀ r_k summed over a sample's rows."""
    g = (scaled * residual[:, None]).reshape(-1, per_sample, scaled.shape[1]).sum(axis=1)
    S = g.T @ g
    for lag_k in range(1, min(lag, len(g) - 1) + 1):
        gamma = g[lag_k:].T @ g[:-lag_k]
        S += (1.0 - lag_k / (lag + 1.0)) * (gamma + gamma.T)
    return S


def least_squares(
    Phi: np.ndarray,
    y: np.ndarray,
    label: str,
    max_condition: float = MAX_CONDITION,
    correlated: tuple[int, int] | None = None,
) -> dict[str, Any]:
    """Θ̂, its std and 95 % interval from ΦΘ = y; refuses a poorly excited Φ (``label`` names it).

    ``correlated`` = (rows per sample, lag in samples): the row errors are serially correlated
    (filtered), and the covariance is Newey–West's (ΦᵀΦ)⁻¹ S (ΦᵀΦ)⁻¹ with that lag instead
    of σ²(ΦᵀΦ)⁻¹, the degrees of freedom those of the independent stretches of the log.
    """
    from scipy.stats import t as student_t

    rows, w = Phi.shape
    if rows <= w:
        raise IdentifyError(
            f"{label}: {rows} rows is not allowed; more than {w} (one per parameter) are needed "
            "(a longer log, or a shorter --window)"
        )
    cond, norms = scaled_condition(Phi)
    if not cond <= max_condition:
        what = "rank deficient" if math.isinf(cond) else f"{cond:.3g}"
        raise IdentifyError(
            f"{label}: excitation condition {what} is not allowed; at most {max_condition:g} "
            "(the motion does not excite every parameter: log an exciting trajectory, e.g. "
            "diagrams/touch_identify_excitation.yaml)"
        )
    scaled = Phi / norms
    solution, *_ = np.linalg.lstsq(scaled, y, rcond=None)
    theta = solution / norms
    residual = Phi @ theta - y
    dof = rows - w
    inverse = np.linalg.inv(scaled.T @ scaled)
    if correlated is None:
        sigma2 = float(residual @ residual) / dof
        cov_scaled = sigma2 * inverse
    else:
        per_sample, lag = correlated
        cov_scaled = inverse @ _newey_west(scaled, residual, per_sample, lag) @ inverse
        cov_scaled *= rows / dof
        dof = max(1, rows // (per_sample * (lag + 1)) - w)
    std = np.sqrt(np.diag(cov_scaled)) / norms
    half = float(student_t.ppf(0.975, dof)) * std
    return dict(
        theta=theta,
        theta_std=std,
        ci95_low=theta - half,
        ci95_high=theta + half,
        condition=cond,
        rows=rows,
        residual_rms=float(np.sqrt(np.mean(residual**2))),
        residual_relative=float(np.linalg.norm(residual) / max(np.linalg.norm(y), 1e-300)),
    )


def _bounded(option: str, value: float, low: float, high: float, what: str) -> None:
    """Refuses ``value`` outside [low, high] in one line naming ``option`` and the range."""
    if not (low * (1.0 - 1e-9) <= value <= high * (1.0 + 1e-9)):
        raise IdentifyError(
            files.not_allowed(option, value, f"from {low:.3g} to {high:.3g} {what}".rstrip())
        )


def check_options(
    t: np.ndarray,
    *,
    method: str,
    window: float,
    lam: float,
    velocity: str,
    smooth: float,
    max_condition: float,
    max_residual: float,
) -> None:
    """Bounds every numeric option by the log it applies to, before anything is allocated.

    Args:
        t: the times of the samples the fit uses (from --start on).
        method: the fit's form, as :func:`identify_log` takes it.
        window: the energy form's window [s].
        lam: the momentum form's filter rate [1/s].
        velocity: where q̇ comes from (``log`` or ``positions``).
        smooth: the half-width of the positions' fit [s].
        max_condition: the largest condition of the scaled data accepted.
        max_residual: the largest unexplained fraction of the data accepted.

    Raises:
        IdentifyError: an option out of its range, in one line naming it and the range.
    """
    h = float(np.median(np.diff(t)))
    length = float(t[-1] - t[0])
    if method == "energy":  # at least 2 samples a window, at most one window in the log
        _bounded("--window", window, 2.0 * h, length, "s (2 log periods to the log's length)")
    else:  # the filter's time constant at least a log period, its memory 3/λ within the log
        _bounded("--lambda", lam, 3.0 / length, 1.0 / h, "/s (3/(log length) to 1/(log period))")
    if velocity == "positions":  # the fit over ±smooth within the log
        _bounded("--smooth", smooth, 0.0, 0.5 * length, "s (0 to half the log's length)")
    _bounded("--max-condition", max_condition, 1.0, 1.0 / RANK_TOL, "")
    if not (0.0 < max_residual < 1.0):
        raise IdentifyError(
            files.not_allowed("--max-residual", max_residual, "a fraction in (0, 1)")
        )


def _segment_rows(
    robot: Any,
    t: np.ndarray,
    q: np.ndarray,
    v_log: np.ndarray,
    tau: np.ndarray,
    segments: list[tuple[int, int]],
    *,
    method: str,
    window: float,
    lam: float,
    velocity: str,
    smooth: float,
    torque_sample: str,
    label: str,
) -> tuple[np.ndarray, np.ndarray]:
    """The rows of (E) or (F) of each kept stretch, stacked (each stretch on its own: (F)'s
    filters start again at its first sample, (E)'s windows lie inside it)."""
    Phis, ys = [], []
    for a, b in segments:
        sl = slice(a, b + 1)
        ts, qs, taus = t[sl], q[sl], tau[sl]
        if velocity == "positions":
            vs = velocity_from_positions(ts, qs, smooth, label)
        else:
            vs = v_log[sl]
        if method == "energy":
            if ts[-1] - ts[0] < window:
                continue
            rows = energy_rows(robot, ts, qs, vs, taus, window, torque_sample)
        else:
            rows = momentum_rows(robot, ts, qs, vs, taus, lam, torque_sample)
        Phis.append(rows["Phi"])
        ys.append(rows["y"])
    if not Phis:
        return np.zeros((0, robot.w)), np.zeros(0)
    return np.vstack(Phis), np.concatenate(ys)


def _what_to_try(excluded: list[Stretch]) -> str:
    reasons = {r for s in excluded for r in s.reasons}
    hints = []
    if REASON_MOTION in reasons:
        hints.append("--velocity positions if v is filtered")
    if REASON_MOTION in reasons or REASON_TORQUE in reasons:
        hints.append("a shorter log_period")
    if REASON_SATURATED in reasons:
        hints.append("a motion within the actuator's limits")
    return ", ".join(hints)


def _excluded_summary(excluded: list[Stretch], limit: int = 3) -> str:
    shown = "; ".join(s.describe() for s in excluded[:limit])
    more = f"; and {len(excluded) - limit} more" if len(excluded) > limit else ""
    return f"excluded {shown}{more}"


def identify_log(
    log: dict[str, np.ndarray],
    scenario: Scenario,
    *,
    method: str = "momentum",
    window: float = DEFAULT_WINDOW,
    lam: float = DEFAULT_LAMBDA,
    velocity: str = "log",
    smooth: float = DEFAULT_SMOOTH,
    torque_sample: str = "auto",
    start: float = 0.0,
    exclude: str = "auto",
    max_condition: float = MAX_CONDITION,
    max_residual: float = MAX_RESIDUAL,
    label: str = "log",
    robot: Any = None,
) -> Identification:
    """Θ̂ in the order of the scenario's regressor from a log's q, q̇ (or its estimate) and τ.

    By default (``exclude="auto"``) the stretches the log cannot resolve are left out
    (:func:`unresolved_stretches`: a transient faster than the log period, e.g. a start-up
    torque of 10³ N·m within 0.1 s logged at 100 Hz, a filtered v, a saturated torque); the
    result's ``info["excluded"]`` lists them. A fit that leaves more than ``max_residual`` of
    the data unexplained is refused.

    Args:
        log: the signals ``t``, ``q``, ``v``, ``tau_applied`` (:func:`read_log`).
        scenario: the arm's scenario (its robot, time model and actuator limits).
        method: the form, (E) ``energy`` or (F) ``momentum`` (:data:`METHODS`).
        window: (E)'s window [s], from 2 log periods to the log's length.
        lam: (F)'s filter rate λ [1/s], from 3/(log length) to 1/(log period).
        velocity: q̇ from the log's ``v`` or from ``positions`` (:data:`VELOCITY_SOURCES`).
        smooth: the half-width of that fit [s], from 0 to half the log's length.
        torque_sample: how τ stands between samples (:data:`TORQUE_SAMPLES`).
        start: only the samples from this time on [s].
        exclude: ``auto`` leaves the unresolved stretches out, ``none`` keeps every sample.
        max_condition: the largest condition of the scaled Φ accepted, 1 to 1/RANK_TOL.
        max_residual: the largest relative residual accepted, in (0, 1).
        label: the log's name in messages.
        robot: the scenario's RobotModel, if already built.

    Returns:
        The :class:`Identification`.

    Raises:
        IdentifyError: bad input (an option out of its range, a log of the wrong shape, a
            motion that does not excite every parameter), in one line naming it.
        IdentifyRefused: a fit the log does not support (nothing resolved, the data not
            explained, a non-finite result), in one line saying why and what to try.
    """
    from satfault_drake.robot import RobotModel

    if method not in METHODS:
        raise IdentifyError(f"--method: {method!r} is not allowed; allowed: {', '.join(METHODS)}")
    if velocity not in VELOCITY_SOURCES:
        raise IdentifyError(
            f"--velocity: {velocity!r} is not allowed; allowed: {', '.join(VELOCITY_SOURCES)}"
        )
    if torque_sample not in TORQUE_SAMPLES:
        raise IdentifyError(
            f"--torque-sample: {torque_sample!r} is not allowed; allowed: "
            f"{', '.join(TORQUE_SAMPLES)}"
        )
    if exclude not in EXCLUDE_MODES:
        raise IdentifyError(
            f"--exclude: {exclude!r} is not allowed; allowed: {', '.join(EXCLUDE_MODES)}"
        )
    for option, value in (
        ("--window", window),
        ("--lambda", lam),
        ("--smooth", smooth),
        ("--start", start),
        ("--max-condition", max_condition),
        ("--max-residual", max_residual),
    ):
        if not math.isfinite(value):
            raise IdentifyError(files.not_allowed(option, value, "a finite number"))
    if not window > 0:
        raise IdentifyError(f"--window: {window!r} is not allowed; a duration > 0 [s]")
    if not smooth >= 0:
        raise IdentifyError(f"--smooth: {smooth!r} is not allowed; a half-width >= 0 [s]")
    if not lam > 0:
        raise IdentifyError(f"--lambda: {lam!r} is not allowed; a rate > 0 [1/s]")
    robot = robot or RobotModel(scenario.robot)
    keep = np.asarray(log["t"], dtype=float) >= start
    if keep.sum() < 3:
        raise IdentifyError(
            f"--start: {start!r} is not allowed; at least 3 samples must follow it "
            f"(the log ends at {float(log['t'][-1]):g} s)"
        )
    log = {k: np.asarray(log[k])[keep] for k in REQUIRED_SIGNALS}
    t = np.asarray(log["t"], dtype=float)
    q = np.asarray(log["q"], dtype=float)
    v_log = np.asarray(log["v"], dtype=float)
    tau = np.asarray(log["tau_applied"], dtype=float)
    if q.shape != (t.size, robot.n) or tau.shape != q.shape or v_log.shape != q.shape:
        raise IdentifyError(
            f"{label}: q, v and tau_applied have shapes {q.shape}, {v_log.shape}, {tau.shape}; "
            f"expected ({t.size}, {robot.n}) for the scenario's {robot.n}-joint arm"
        )
    check_options(
        t,
        method=method,
        window=window,
        lam=lam,
        velocity=velocity,
        smooth=smooth,
        max_condition=max_condition,
        max_residual=max_residual,
    )
    torque_sample = resolve_torque_sample(scenario, t, torque_sample)
    h = float(np.median(np.diff(t)))
    with files.runtime_warnings() as warned:
        if exclude == "auto":
            segments, excluded = unresolved_stretches(
                t,
                q,
                v_log if velocity == "log" else None,
                tau,
                torque_sample,
                getattr(scenario.actuator, "u_max", None),
            )
        else:
            segments, excluded = [(0, t.size - 1)], []
        kept_s = sum(float(t[b] - t[a]) for a, b in segments)
        excluded_fraction = 1.0 - kept_s / float(t[-1] - t[0])
        if excluded_fraction > MAX_EXCLUDED:
            raise IdentifyRefused(
                f"{label}: {excluded_fraction:.0%} of the log is not resolved at its {h:.3g} s "
                f"period, more than {MAX_EXCLUDED:.0%} ({_excluded_summary(excluded)}); try "
                f"{_what_to_try(excluded)}, or --exclude none to keep every sample"
            )
        Phi, y = _segment_rows(
            robot,
            t,
            q,
            v_log,
            tau,
            segments,
            method=method,
            window=window,
            lam=lam,
            velocity=velocity,
            smooth=smooth,
            torque_sample=torque_sample,
            label=label,
        )
        if excluded and Phi.shape[0] <= robot.w:
            raise IdentifyRefused(
                f"{label}: too little of the log is left to fit ({_excluded_summary(excluded)}); "
                f"try {_what_to_try(excluded)}, or a longer log"
            )
        correlated = None
        if method == "momentum":  # the filter's memory: about 3/λ (5 %), plus the velocity fit
            span = 3.0 / lam + (smooth if velocity == "positions" else 0.0)
            correlated = (robot.n, int(math.ceil(span / h)))
        fit = least_squares(Phi, y, label, max_condition, correlated)
        sensitivity = None
        if velocity == "positions":  # Θ̂'s change when the velocity fit's half-width doubles
            wider = min(2.0 * smooth, 0.5 * float(t[-1] - t[0]))
            Phi2, y2 = _segment_rows(
                robot,
                t,
                q,
                v_log,
                tau,
                segments,
                method=method,
                window=window,
                lam=lam,
                velocity=velocity,
                smooth=wider,
                torque_sample=torque_sample,
                label=label,
            )
            if Phi2.shape == Phi.shape:
                norms = np.linalg.norm(Phi2, axis=0)
                norms[norms == 0] = 1.0
                theta2 = np.linalg.lstsq(Phi2 / norms, y2, rcond=None)[0] / norms
                sensitivity = np.abs(theta2 - fit["theta"])
                quantile = (fit["ci95_high"] - fit["theta"]) / fit["theta_std"]
                fit["theta_std"] = np.sqrt(fit["theta_std"] ** 2 + sensitivity**2)
                fit["ci95_low"] = fit["theta"] - quantile * fit["theta_std"]
                fit["ci95_high"] = fit["theta"] + quantile * fit["theta_std"]
    if warned:
        raise IdentifyRefused(
            f"{label}: the fit's arithmetic is not finite ({warned[0]}): the log's values are "
            "too large for its rows (a diverged run?); try --start after the stretch or a "
            "log of a bounded motion"
        )
    numbers = [fit["theta"], fit["theta_std"], fit["ci95_low"], fit["ci95_high"]]
    if not all(np.all(np.isfinite(x)) for x in numbers) or not math.isfinite(fit["residual_rms"]):
        raise IdentifyRefused(
            f"{label}: the fit gives non-finite parameters or intervals; try a log of an "
            "exciting, bounded motion"
        )
    if not fit["residual_relative"] <= max_residual:
        note = f"; {_excluded_summary(excluded)}" if excluded else ""
        raise IdentifyRefused(
            f"{label}: the fit does not explain the data: relative residual "
            f"{fit['residual_relative']:.2g}, at most {max_residual:g} accepted{note}; try "
            "--start after a transient, a log at a shorter log_period, an exciting motion "
            "within the actuator's limits, or check that tau_applied is the torque the "
            "scenario's arm received"
        )
    names = list(getattr(robot.regressor, "names", [f"theta_{i + 1}" for i in range(robot.w)]))
    info: dict[str, Any] = {
        "regressor": scenario.robot.regressor,
        "urdf": scenario.robot.urdf,
        "samples": int(sum(b - a + 1 for a, b in segments)),
        "t_range": [float(t[0]), float(t[-1])],
        "velocity": velocity,
        "smooth_s": smooth if velocity == "positions" else None,
        "velocity_fit_sensitivity": None if sensitivity is None else sensitivity.tolist(),
        "torque_sample": torque_sample,
        "residual_relative": fit["residual_relative"],
        "residual_limit": max_residual,
        "condition_limit": max_condition,
        "exclude": exclude,
        "excluded": [s.as_dict() for s in excluded],
        "excluded_fraction": excluded_fraction,
    }
    if method == "energy":
        info["window_s"] = window
    else:
        info["lambda"] = lam
    return Identification(
        theta=fit["theta"],
        theta_std=fit["theta_std"],
        ci95_low=fit["ci95_low"],
        ci95_high=fit["ci95_high"],
        condition=fit["condition"],
        rows=fit["rows"],
        residual_rms=fit["residual_rms"],
        method=method,
        names=names,
        theta_true=np.asarray(robot.theta_true, dtype=float).copy(),
        info=info,
    )


def identify_run(
    run_dir: str | Path, scenario_file: str | Path | None = None, **options: Any
) -> Identification:
    """:func:`identify_log` on a run folder (or a log file with its scenario file)."""
    log_path, scenario = read_run(run_dir, scenario_file)
    from satfault_drake.robot import RobotModel

    robot = RobotModel(scenario.robot)
    log = read_log(log_path, robot.n)
    result = identify_log(log, scenario, label=str(log_path), robot=robot, **options)
    result.info["log"] = str(log_path)
    return result


def write_json(result: Identification, out: str | Path, *, force: bool = False) -> Path:
    """Writes the identification as JSON atomically (a temporary file beside it, then renamed).

    The path is resolved first (``..`` and the links of its folders:
    :func:`satfault_drake.files.check_output_file`). An existing ``out`` is refused unless
    ``force``, and a file made there meanwhile is never replaced without it; nothing is written
    on any error.
    """
    out = Path(out)
    target = files.check_output_file(out, force)
    if not target.parent.is_dir():
        raise IdentifyError(f"--out {out}: the folder {out.parent} does not exist")
    text = json.dumps(result.as_dict(), indent=2, allow_nan=False) + "\n"
    try:
        files.write_atomic(target, text, replace=force)
    except FileExistsError:
        raise IdentifyError(f"--out {out}: already exists; use --force to replace it") from None
    return out
