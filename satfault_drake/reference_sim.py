"""Independent reference of the closed loops, in plain numpy/scipy (no Drake).

This module re-implements, from closed forms only, what the Drake diagram simulates for the
paper's two-link vertical arm (Ngo & Liu, "Adaptive Tracking Control of Robotic Manipulator
Subjected to Actuator Saturation and Partial Loss of Effectiveness", JDSMC 2024, section 4), so
that the diagram can be cross-checked against it and so that benchmarks have a "plain scipy
script" baseline. It imports nothing from the package but the :class:`Scenario` dataclass.

The model (PAPER.md section 2), with c1 = cos q1, c2 = cos q2, s2 = sin q2, c12 = cos(q1 + q2):

* plant (1)/(3): M(q) q̈ + C(q, q̇) q̇ + G(q) = sat((1 − δ(t)) ⊙ τᵖ), limits ±ū (4), with
  M = [[Θ1 + Θ2 + 2Θ3 c2, Θ2 + Θ3 c2], [Θ2 + Θ3 c2, Θ2]], C = Θ3 s2 [[−q̇2, −(q̇1 + q̇2)], [q̇1, 0]]
  (Christoffel form, Property 1), G = [Θ4 g c1 + Θ3 (g/l1) c12, Θ3 (g/l1) c12], and
  Θ = [I1 + m1 lc1² + m2 l1², I2 + m2 lc2², m2 l1 lc2, m1 lc1 + m2 l1] = [2.265, 0.414, 0.63, 1.8];
* kinematics X = h(q) = [l1 c1 + l2 c12, l1 s1 + l2 s12], J = ∂h/∂q, J̇ in closed form;
* regressor Y(q, q̇, b, a) with M a + C(q, q̇) b + G = YΘ (Property 2);
* reference: e = X − X^d, ė = J q̇ − Ẋ^d, q̇r = J⁻¹(Ẋ^d − λe), s = q̇ − q̇r, and
  q̈r = J⁻¹(Ẍ^d − λė − J̇ q̇r) (``exact``, PAPER.md 4.1) or J⁻¹(Ẍ^d − λė) (``paper``, as in (2)).

The laws (``controller.law``):

* ``ideal``, eq. (2): τᵖ = YΘ̂ − K_s s − JᵀK_J J s, Θ̂̇ = −Γ Yᵀ s;
* ``aux``, eqs. (5)-(6): τᵖ = (2) + K_P ξ, Θ̂̇ = −Γ Yᵀ s, Δτ = sat(τᵖ) − τᵖ and
  ξ̇ = −K_ξ ξ − (|sᵀΔτ| + ½‖Δτ‖²)/‖ξ‖² ξ + Δτ if ‖ξ‖ > ν, else 0;
* ``proposed``, eqs. (15)-(19): τ* = YΘ̂ − K_s s − JᵀK_J J s + K_P ξ ⊙ σ(s), τᵖ = τ* ⊘ (1 − δ̂),
  Ū = max(|τᵖ| − ū, 0), ξ̇ = −K_ξ ξ + Ū (15), δ̂̇ = Proj_[0, δ̂_max](−e^(−K_δ‖ξ‖) Γ_δ (τᵖ ⊙ s))
  (18, PAPER.md 4.4), Θ̂̇ = −e^(−K‖ξ‖) Γ Yᵀ s (19, gated with K as PAPER.md 4.2 decides);
  σ = sgn (sgn(0) = 0) or tanh(s/ε) (PAPER.md 4.5).

Only the continuous time model is implemented (``scenario.time_model`` is ignored). The fault
acts from ``actuator.fault_onset`` on: δ(t) = 0 before it and ``actuator.delta`` from it; the
integration is split at the onset so that the solver never steps over the switch.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
from scipy.integrate import solve_ivp

from satfault_drake.scenario import Scenario

# --------------------------------------------------------------------------------------------
# The paper's two-link arm (section 4).

M1, M2 = 1.2, 0.6
I1, I2 = 0.24, 0.12
L1, L2 = 1.5, 1.4
LC1, LC2 = L1 / 2, L2 / 2
GRAVITY = 9.81
THETA_TRUE = np.array(
    [I1 + M1 * LC1**2 + M2 * L1**2, I2 + M2 * LC2**2, M2 * L1 * LC2, M1 * LC1 + M2 * L1]
)
_G_OVER_L1 = GRAVITY / L1

# The laws the reference implements, by their ``controller.law`` name, each as its ξ filter
# (None, the auxiliary filter (5) of law (6), the bumpless-transfer filter (15) of the
# proposed law): the state layout and the right-hand side follow from it.
FORMS = {"ideal": None, "aux": "auxiliary", "proposed": "bumpless"}
LAWS = tuple(FORMS)


def mass_matrix(q: np.ndarray, theta: np.ndarray = THETA_TRUE) -> np.ndarray:
    """M(q) for the parameter vector ``theta``."""
    c2 = math.cos(q[1])
    m12 = theta[1] + theta[2] * c2
    return np.array([[theta[0] + theta[1] + 2.0 * theta[2] * c2, m12], [m12, theta[1]]])


def coriolis_matrix(q: np.ndarray, v: np.ndarray, theta: np.ndarray = THETA_TRUE) -> np.ndarray:
    """C(q, q̇) in Christoffel form (Ṁ − 2C skew)."""
    h = theta[2] * math.sin(q[1])
    return np.array([[-h * v[1], -h * (v[0] + v[1])], [h * v[0], 0.0]])


def gravity(q: np.ndarray, theta: np.ndarray = THETA_TRUE) -> np.ndarray:
    """G(q), the gradient of the potential energy (gravity along −y)."""
    g12 = theta[2] * _G_OVER_L1 * math.cos(q[0] + q[1])
    return np.array([theta[3] * GRAVITY * math.cos(q[0]) + g12, g12])


def forward_kinematics(q: np.ndarray) -> np.ndarray:
    """X = h(q), the end-effector position [m]."""
    q12 = q[0] + q[1]
    return np.array(
        [L1 * math.cos(q[0]) + L2 * math.cos(q12), L1 * math.sin(q[0]) + L2 * math.sin(q12)]
    )


def jacobian(q: np.ndarray) -> np.ndarray:
    """J(q) = ∂h/∂q."""
    q12 = q[0] + q[1]
    c1, s1, c12, s12 = math.cos(q[0]), math.sin(q[0]), math.cos(q12), math.sin(q12)
    return np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])


def jacobian_dot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """J̇(q, q̇) = dJ/dt along the velocity q̇."""
    q12 = q[0] + q[1]
    c1, s1, c12, s12 = math.cos(q[0]), math.sin(q[0]), math.cos(q12), math.sin(q12)
    w1, w12 = v[0], v[0] + v[1]
    return np.array(
        [
            [-L1 * c1 * w1 - L2 * c12 * w12, -L2 * c12 * w12],
            [-L1 * s1 * w1 - L2 * s12 * w12, -L2 * s12 * w12],
        ]
    )


def regressor(q: np.ndarray, v: np.ndarray, b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Y(q, q̇, b, a) ∈ R^{2×4} with M(q) a + C(q, q̇) b + G(q) = YΘ (b = q̇r, a = q̈r)."""
    c1, c2, s2 = math.cos(q[0]), math.cos(q[1]), math.sin(q[1])
    gc12 = _G_OVER_L1 * math.cos(q[0] + q[1])
    a1, a2, b1, b2 = a[0], a[1], b[0], b[1]
    return np.array(
        [
            [a1, a1 + a2, c2 * (2.0 * a1 + a2) - s2 * (v[1] * b1 + (v[0] + v[1]) * b2) + gc12,
             GRAVITY * c1],
            [0.0, a1 + a2, c2 * a1 + s2 * v[0] * b1 + gc12, 0.0],
        ]
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# Scenario checks.

_URDF_PACKAGE = "package://satfault_drake/"


def _check_urdf(urdf: str) -> None:
    """Checks that the URDF is the paper's arm, whose constants this module hard-codes."""
    if urdf.startswith(_URDF_PACKAGE):
        path = Path(__file__).resolve().parent / urdf[len(_URDF_PACKAGE) :]
    else:
        path = Path(urdf)
    if not path.is_file():
        raise ValueError(f"robot.urdf: {urdf!r}: no such file")
    root = ElementTree.parse(path).getroot()
    moving = [j for j in root.findall("joint") if j.get("type") != "fixed"]
    links = {link.get("name"): link for link in root.findall("link")}
    if len(moving) != 2:
        raise ValueError(f"robot.urdf: the reference needs the two-link arm; {urdf!r} has "
                         f"{len(moving)} moving joints")  # fmt: skip
    expected = ((M1, I1, LC1), (M2, I2, LC2))
    for joint, (mass, inertia, lc) in zip(moving, expected, strict=True):
        link = links.get(joint.find("child").get("link"))
        inertial = link.find("inertial") if link is not None else None
        try:
            got_mass = float(inertial.find("mass").get("value"))
            got_inertia = float(inertial.find("inertia").get("iyy"))
            got_lc = float(inertial.find("origin").get("xyz").split()[0])
        except (AttributeError, TypeError, ValueError):
            raise ValueError(f"robot.urdf: {urdf!r} is not the paper's two-link arm") from None
        if not np.allclose([got_mass, got_inertia, got_lc], [mass, inertia, lc], rtol=1e-9):
            raise ValueError(
                f"robot.urdf: {urdf!r} differs from the paper's arm (link {link.get('name')}: "
                f"m, I, lc = {got_mass}, {got_inertia}, {got_lc}; expected {mass}, {inertia}, {lc})"
            )


def _vec(value: list[float], n: int, field: str) -> np.ndarray:
    out = np.asarray(value, dtype=float)
    if out.shape != (n,):
        raise ValueError(f"{field}: expected {n} entries, got {list(value)!r}")
    return out


def _check_scenario(scenario: Scenario) -> None:
    r = scenario.robot
    if r.regressor != "analytic":
        raise ValueError(f"robot.regressor: {r.regressor!r}; the reference has only 'analytic'")
    if list(r.task_axes) != [0, 2]:
        raise ValueError(f"robot.task_axes: {r.task_axes!r}; the reference needs [0, 2] (x, z)")
    if len(scenario.initial.q) != 2:
        raise ValueError(f"initial.q: {scenario.initial.q!r}; the reference needs 2 joints")
    if scenario.trajectory.harmonics:
        raise ValueError("trajectory.harmonics: the reference has the single sinusoid only")
    _check_urdf(r.urdf)
    if scenario.controller.law not in LAWS:
        raise ValueError(f"controller.law: {scenario.controller.law!r}; allowed: {LAWS}")
    if scenario.controller.qr_ddot not in ("exact", "paper"):
        raise ValueError(f"controller.qr_ddot: {scenario.controller.qr_ddot!r}")
    if scenario.controller.sign_function not in ("sgn", "tanh"):
        raise ValueError(f"controller.sign_function: {scenario.controller.sign_function!r}")
    if not (scenario.duration > 0 and 0 < scenario.log_period <= scenario.duration):
        raise ValueError("duration and log_period must satisfy 0 < log_period <= duration")


# --------------------------------------------------------------------------------------------
# The closed loop.


class _ClosedLoop:
    """The closed loop of one scenario: state layout, right-hand side and logged signals.

    State y = [q (2), q̇ (2), Θ̂ (4)] for ``ideal``, + [ξ (2)] for ``aux``,
    + [δ̂ (2), ξ (2)] for ``proposed``.
    """

    def __init__(self, scenario: Scenario) -> None:
        _check_scenario(scenario)
        c, g, a = scenario.controller, scenario.controller.gains, scenario.actuator
        tr = scenario.trajectory
        self.law = c.law
        self.filter = FORMS[c.law]
        self.exact_qr_ddot = c.qr_ddot == "exact"
        self.use_tanh = c.sign_function == "tanh"
        self.tanh_epsilon = float(c.tanh_epsilon)
        self.delta_hat_max = float(c.delta_hat_max)
        self.nu = float(c.nu)
        self.K_s = _vec(g.K_s, 2, "controller.gains.K_s")
        self.K_J = _vec(g.K_J, 2, "controller.gains.K_J")
        self.lam = _vec(g.lam, 2, "controller.gains.lam")
        self.Gamma = _vec(g.Gamma, 4, "controller.gains.Gamma")

        def own(name: str, size: int) -> np.ndarray:  # a gain of the laws that read it
            value = getattr(g, name, None)
            return (
                np.zeros(size) if value is None else _vec(value, size, f"controller.gains.{name}")
            )

        self.K_P, self.K_xi, self.Gamma_delta = own("K_P", 2), own("K_xi", 2), own("Gamma_delta", 2)
        self.K = float(getattr(g, "K", 0.0))
        self.K_delta = float(getattr(g, "K_delta", 0.0))
        self.u_max = _vec(a.u_max, 2, "actuator.u_max")
        self.delta = _vec(a.delta, 2, "actuator.delta")
        self.fault_onset = float(a.fault_onset)
        self.center = _vec(tr.center, 2, "trajectory.center")
        self.rate = _vec(tr.rate, 2, "trajectory.rate")
        self.amplitude = _vec(tr.amplitude, 2, "trajectory.amplitude")
        self.frequency = _vec(tr.frequency, 2, "trajectory.frequency")
        self.phase = _vec(tr.phase, 2, "trajectory.phase")
        i = scenario.initial
        parts = [
            _vec(i.q, 2, "initial.q"),
            _vec(i.v, 2, "initial.v"),
            _vec(i.theta_hat, 4, "initial.theta_hat"),
        ]
        if self.filter == "auxiliary":
            parts.append(_vec(i.xi, 2, "initial.xi"))
        elif self.filter == "bumpless":
            parts += [_vec(i.delta_hat, 2, "initial.delta_hat"), _vec(i.xi, 2, "initial.xi")]
        self.y0 = np.concatenate(parts)
        self.zeros2 = np.zeros(2)

    def _sat(self, u: np.ndarray) -> np.ndarray:
        """sat(u) of (4), element-wise to ±ū (ū may be inf)."""
        return np.minimum(np.maximum(u, -self.u_max), self.u_max)

    def delta_at(self, t: float) -> np.ndarray:
        """δ(t): zero before the fault onset, ``actuator.delta`` from it on."""
        return self.delta if t >= self.fault_onset else self.zeros2

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """X^d(t), Ẋ^d(t), Ẍ^d(t)."""
        arg = self.frequency * t + self.phase
        sin, cos = np.sin(arg), np.cos(arg)
        af = self.amplitude * self.frequency
        return (
            self.center + self.rate * t + self.amplitude * sin,
            self.rate + af * cos,
            -af * self.frequency * sin,
        )

    def evaluate(
        self, t: float, y: np.ndarray, delta: np.ndarray, signals: bool = False
    ) -> np.ndarray | tuple[np.ndarray, dict[str, np.ndarray]]:
        """ẏ at (t, y) with fault δ; with ``signals`` also the dict of logged algebraic signals."""
        q, v, theta_hat = y[0:2], y[2:4], y[4:8]
        form = self.filter
        q12 = q[0] + q[1]
        c1, s1, c12, s12 = math.cos(q[0]), math.sin(q[0]), math.cos(q12), math.sin(q12)

        # Kinematics and the reference (q̇r, q̈r, s).
        X = np.array([L1 * c1 + L2 * c12, L1 * s1 + L2 * s12])
        J = np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])
        J_inv = np.array([[J[1, 1], -J[0, 1]], [-J[1, 0], J[0, 0]]]) / (
            J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
        )
        Xd, Xd_dot, Xd_ddot = self.desired(t)
        e = X - Xd
        e_dot = J @ v - Xd_dot
        qr_dot = J_inv @ (Xd_dot - self.lam * e)
        s = v - qr_dot
        rhs_a = Xd_ddot - self.lam * e_dot
        if self.exact_qr_ddot:
            rhs_a = rhs_a - jacobian_dot(q, v) @ qr_dot
        qr_ddot = J_inv @ rhs_a
        Y = regressor(q, v, qr_dot, qr_ddot)

        # The control law.
        tau = Y @ theta_hat - self.K_s * s - J.T @ (self.K_J * (J @ s))
        theta_hat_dot = -self.Gamma * (Y.T @ s)
        if form is None:  # law (2)
            xi = delta_hat = self.zeros2
            tau_p = tau
            tail = ()
        elif form == "auxiliary":  # law (6)
            xi, delta_hat = y[8:10], self.zeros2
            tau_p = tau + self.K_P * xi
            d_tau = self._sat(tau_p) - tau_p
            xi_norm2 = xi @ xi
            if xi_norm2 > self.nu * self.nu:
                gain = (abs(s @ d_tau) + 0.5 * (d_tau @ d_tau)) / xi_norm2
                xi_dot = -self.K_xi * xi - gain * xi + d_tau
            else:
                xi_dot = self.zeros2
            tail = (xi_dot,)
        else:  # proposed
            delta_hat, xi = y[8:10], y[10:12]
            sigma = np.tanh(s / self.tanh_epsilon) if self.use_tanh else np.sign(s)
            tau_p = (tau + self.K_P * xi * sigma) / (1.0 - delta_hat)
            u_bar = np.maximum(np.abs(tau_p) - self.u_max, 0.0)
            xi_dot = -self.K_xi * xi + u_bar
            xi_norm = math.sqrt(xi @ xi)
            theta_hat_dot *= math.exp(-self.K * xi_norm)
            raw = -math.exp(-self.K_delta * xi_norm) * self.Gamma_delta * (tau_p * s)
            blocked = ((delta_hat <= 0.0) & (raw < 0.0)) | (
                (delta_hat >= self.delta_hat_max) & (raw > 0.0)
            )
            delta_hat_dot = np.where(blocked, 0.0, raw)
            tail = (delta_hat_dot, xi_dot)

        # The actuator (3)-(4) and the plant (1).
        tau_applied = self._sat((1.0 - delta) * tau_p)
        M = mass_matrix(q)
        bias = coriolis_matrix(q, v) @ v + gravity(q)
        r = tau_applied - bias
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        v_dot = np.array([M[1, 1] * r[0] - M[0, 1] * r[1], M[0, 0] * r[1] - M[1, 0] * r[0]]) / det
        y_dot = np.concatenate((v, v_dot, theta_hat_dot, *tail))
        if not signals:
            return y_dot

        theta_err = theta_hat - THETA_TRUE
        V_theta = 0.5 * (theta_err @ (theta_err / self.Gamma))
        V = 0.5 * (s @ (M @ s))
        if form == "bumpless":
            delta_err = delta_hat - delta
            V_delta = 0.5 * (delta_err @ (delta_err / self.Gamma_delta))
            with np.errstate(over="ignore", invalid="ignore"):
                V = (
                    V
                    + np.exp(self.K * xi_norm) * V_theta
                    + np.exp(self.K_delta * xi_norm) * V_delta
                    + 0.5 * (xi @ xi)
                )
        else:
            V = V + V_theta + 0.5 * (xi @ xi)
        return y_dot, {
            "x": X,
            "x_d": Xd,
            "e": e,
            "s": s,
            "tau_cmd": tau_p,
            "tau_applied": tau_applied,
            "xi": xi,
            "delta_hat": delta_hat,
            "V": V,
        }

    def rhs(self, delta: np.ndarray) -> Callable[[float, np.ndarray], np.ndarray]:
        """f(t, y) with the fault δ held constant (one integration segment)."""
        evaluate = self.evaluate

        def f(t: float, y: np.ndarray) -> np.ndarray:
            return evaluate(t, y, delta)

        return f


# --------------------------------------------------------------------------------------------
# Public API.


def log_times(scenario: Scenario) -> np.ndarray:
    """The log grid t_k = k · log_period, k = 0 … N − 1, N = ⌊duration/log_period + 1e-9⌋ + 1."""
    n = int(np.floor(scenario.duration / scenario.log_period + 1e-9)) + 1
    return np.arange(n) * scenario.log_period


def reference_rhs(
    scenario: Scenario,
) -> tuple[Callable[[float, np.ndarray], np.ndarray], np.ndarray]:
    """The closed loop as ``(f, y0)`` for ``solve_ivp(f, (0, duration), y0)``.

    ``f(t, y)`` applies δ(t) = 0 before ``actuator.fault_onset`` and ``actuator.delta`` from it
    on; with an onset inside the run, integrate piecewise (as :func:`simulate_reference` does)
    so the solver does not step over the switch. The state is y = [q, q̇, Θ̂] (``ideal``),
    [q, q̇, Θ̂, ξ] (``aux``) or [q, q̇, Θ̂, δ̂, ξ] (``proposed``). Raises ValueError for a
    scenario that is not the paper's two-link arm.
    """
    loop = _ClosedLoop(scenario)
    evaluate, delta_at = loop.evaluate, loop.delta_at

    def f(t: float, y: np.ndarray) -> np.ndarray:
        return evaluate(t, y, delta_at(t))

    return f, loop.y0.copy()


def simulate_reference(
    scenario: Scenario,
    *,
    method: str = "RK45",
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_step: float = 0.01,
) -> dict[str, np.ndarray]:
    """Simulates the scenario's closed loop (continuous time) with ``scipy.integrate.solve_ivp``.

    The integration is split at ``actuator.fault_onset`` when it falls inside (0, duration), the
    state being carried over. Returns the log on the grid :func:`log_times`: ``t`` (N,), ``q``,
    ``v``, ``x``, ``x_d``, ``e``, ``s``, ``tau_cmd`` (= τᵖ), ``tau_applied``, ``xi``,
    ``delta_hat`` (N, 2; zeros for laws without that state), ``theta_hat`` (N, 4), ``V`` (N,),
    and ``nfev`` (a 0-d integer array: right-hand-side evaluations over all segments). The
    algebraic signals are recomputed from the interpolated state at the logged times.
    Raises ValueError for a scenario outside the paper's two-link arm, RuntimeError if the
    solver fails.
    """
    loop = _ClosedLoop(scenario)
    t_log = log_times(scenario)
    t_end = max(float(scenario.duration), float(t_log[-1]))
    onset = loop.fault_onset
    if 0.0 < onset < t_end:
        segments = [(0.0, onset, loop.zeros2), (onset, t_end, loop.delta)]
    else:
        segments = [(0.0, t_end, loop.delta_at(0.0))]

    y = loop.y0.copy()
    nfev = 0
    states = []
    for k, (t0, t1, delta) in enumerate(segments):
        last = k == len(segments) - 1
        # Each logged time belongs to one segment: [t0, t1) except for the last, [t0, t1].
        t_seg = t_log[(t_log >= t0) & ((t_log <= t1) if last else (t_log < t1))]
        t_eval = t_seg if last else np.append(t_seg, t1)  # t1: the state to carry over
        sol = solve_ivp(
            loop.rhs(delta),
            (t0, t1),
            y,
            method=method,
            t_eval=t_eval,
            rtol=rtol,
            atol=atol,
            max_step=max_step,
        )
        if sol.status != 0:
            raise RuntimeError(f"solve_ivp failed on [{t0}, {t1}]: {sol.message}")
        nfev += sol.nfev
        states.append(sol.y[:, : t_seg.size].T)
        y = sol.y[:, -1].copy()
    Y = np.concatenate(states)
    if Y.shape[0] != t_log.size:
        raise RuntimeError(f"logged {Y.shape[0]} samples, expected {t_log.size}")

    n = t_log.size
    log: dict[str, np.ndarray] = {"t": t_log, "q": Y[:, 0:2].copy(), "v": Y[:, 2:4].copy()}
    log["theta_hat"] = Y[:, 4:8].copy()
    keys2 = ("x", "x_d", "e", "s", "tau_cmd", "tau_applied", "xi", "delta_hat")
    for key in keys2:
        log[key] = np.empty((n, 2))
    log["V"] = np.empty(n)
    for k in range(n):
        t = float(t_log[k])
        _, sig = loop.evaluate(t, Y[k], loop.delta_at(t), signals=True)
        for key in keys2:
            log[key][k] = sig[key]
        log["V"][k] = sig["V"]
    log["nfev"] = np.array(nfev)
    return log
