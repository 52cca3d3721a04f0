"""Each block alone, on every backend, on a fixed context (FixValue on its inputs), against
values derived by hand or from the plant's own kinematics and dynamics, not from the block's
equation. The sampled forms and the fault onset are run by a Simulator on the block alone."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from satfault_drake.scenario import (
    ActuatorConfig,
    ControllerConfig,
    GainsConfig,
    InitialConfig,
    TimeModelConfig,
    TrajectoryConfig,
)
from satfault_drake.systems import (
    BLOCK_BACKENDS,
    Setup,
    actuator,
    auxiliary_filter,
    build,
    bumpless_transfer_filter,
    controller,
    desired_trajectory,
    fault_compensation,
    fault_estimator,
    lyapunov_monitor,
    parameter_estimator,
    regressor,
    task_space_reference,
)

backends = pytest.mark.parametrize("backend", list(BLOCK_BACKENDS))
CONTINUOUS = TimeModelConfig()


def sampled(period: float) -> TimeModelConfig:
    return TimeModelConfig(kind="sampled", period=period)


def fixed(system, **inputs):
    context = system.CreateDefaultContext()
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(context, np.asarray(value, dtype=float))
    return context


def out(system, context, name):
    return system.GetOutputPort(name).Eval(context)


def derivatives(system, context):
    return system.EvalTimeDerivatives(context).CopyToVector()


def advanced(system, context, t):
    """The context after a Simulator has run the block alone to time t."""
    simulator = Simulator(system, context)
    simulator.AdvanceTo(t)
    return simulator.get_context()


@backends
def test_desired_trajectory_is_the_papers(backend):
    traj = build(desired_trajectory.declare(Setup.of(trajectory=TrajectoryConfig())), backend)
    context = traj.CreateDefaultContext()
    context.SetTime(2.0)
    np.testing.assert_allclose(
        out(traj, context, "x_d"), [1.2 + 0.5 * np.sin(0.6), 1 + 0.3 * np.cos(0.6)], atol=1e-15
    )
    np.testing.assert_allclose(
        out(traj, context, "xd_dot"), [0.15 * np.cos(0.6), -0.09 * np.sin(0.6)], atol=1e-15
    )
    np.testing.assert_allclose(
        out(traj, context, "xd_ddot"), [-0.045 * np.sin(0.6), -0.027 * np.cos(0.6)], atol=1e-15
    )


@backends
def test_reference_block(robot, backend):
    q, v = np.array([0.3, 1.2]), np.array([0.4, -0.7])
    xd, xdd, xddd = np.array([1.5, 1.1]), np.array([0.1, -0.2]), np.array([0.05, 0.02])
    gains = GainsConfig(lam=[20.0, 20.0])
    ref = build(
        task_space_reference.declare(Setup.of(robot, controller=ControllerConfig(gains=gains))),
        backend,
    )
    context = fixed(ref, state=np.r_[q, v], x_d=xd, xd_dot=xdd, xd_ddot=xddd)
    c1, s1, c12, s12 = np.cos(0.3), np.sin(0.3), np.cos(1.5), np.sin(1.5)
    x = np.array([1.5 * c1 + 1.4 * c12, 1.5 * s1 + 1.4 * s12])
    J = np.array([[-1.5 * s1 - 1.4 * s12, -1.4 * s12], [1.5 * c1 + 1.4 * c12, 1.4 * c12]])
    e = x - xd
    qr_dot = np.linalg.solve(J, xdd - 20 * e)
    np.testing.assert_allclose(out(ref, context, "x"), x, atol=1e-12)
    np.testing.assert_allclose(out(ref, context, "e"), e, atol=1e-12)
    np.testing.assert_allclose(out(ref, context, "qr_dot"), qr_dot, atol=1e-10)
    np.testing.assert_allclose(out(ref, context, "s"), v - qr_dot, atol=1e-10)
    np.testing.assert_allclose(out(ref, context, "J"), J.ravel(), atol=1e-12)
    # J̇ in closed form: d/dt of J along q̇.
    w1, w12 = v[0], v.sum()
    Jdot = np.array(
        [
            [-1.5 * c1 * w1 - 1.4 * c12 * w12, -1.4 * c12 * w12],
            [-1.5 * s1 * w1 - 1.4 * s12 * w12, -1.4 * s12 * w12],
        ]
    )
    e_dot = J @ v - xdd
    np.testing.assert_allclose(out(ref, context, "e_dot"), e_dot, atol=1e-12)
    qr_ddot = np.linalg.solve(J, xddd - 20 * e_dot - Jdot @ qr_dot)
    np.testing.assert_allclose(out(ref, context, "qr_ddot"), qr_ddot, atol=1e-8)
    paper = ControllerConfig(gains=gains, qr_ddot="paper")
    paper_ref = build(task_space_reference.declare(Setup.of(robot, controller=paper)), backend)
    context = fixed(paper_ref, state=np.r_[q, v], x_d=xd, xd_dot=xdd, xd_ddot=xddd)
    np.testing.assert_allclose(
        out(paper_ref, context, "qr_ddot"), np.linalg.solve(J, xddd - 20 * e_dot), atol=1e-10
    )


@backends
def test_reference_block_damped_least_squares(robot, backend):
    q, v = np.array([0.3, 1.2]), np.array([0.4, -0.7])
    xd, xdd = np.array([1.5, 1.1]), np.array([0.1, -0.2])
    config = ControllerConfig(gains=GainsConfig(lam=[20.0, 20.0]), damping=0.1)
    ref = build(task_space_reference.declare(Setup.of(robot, controller=config)), backend)
    context = fixed(ref, state=np.r_[q, v], x_d=xd, xd_dot=xdd, xd_ddot=np.zeros(2))
    J = robot.jacobian(q)  # the plant's own Jacobian
    qr_dot = J.T @ np.linalg.solve(
        J @ J.T + 0.01 * np.eye(2), xdd - 20 * (robot.ee_position(q) - xd)
    )
    np.testing.assert_allclose(out(ref, context, "qr_dot"), qr_dot, atol=1e-10)


@backends
def test_regressor_block(robot, backend):
    reg = build(regressor.declare(Setup.of(robot)), backend)
    q, v, b, a = (
        np.array([0.2, 0.9]),
        np.array([0.5, -0.3]),
        np.array([1.0, 2.0]),
        np.array([-0.5, 0.25]),
    )
    context = fixed(reg, state=np.r_[q, v], qr_dot=b, qr_ddot=a)
    # Property 2 against the plant's own dynamics: Y Θ = M q̈r + C(q, q̇) q̇r + G.
    tau = robot.mass_matrix(q) @ a + robot.coriolis_times(q, v, b) + robot.gravity(q)
    Y = out(reg, context, "Y").reshape(2, 4)
    np.testing.assert_allclose(Y @ robot.theta_true, tau, atol=1e-10)
    c1, c2, s2, c12 = np.cos(0.2), np.cos(0.9), np.sin(0.9), np.cos(1.1)  # and by hand
    g = 9.81
    by_hand = np.array(
        [
            [
                a[0],
                a.sum(),
                c2 * (2 * a[0] + a[1]) - s2 * (v[1] * b[0] + v.sum() * b[1]) + g / 1.5 * c12,
                g * c1,
            ],
            [0.0, a.sum(), c2 * a[0] + s2 * v[0] * b[0] + g / 1.5 * c12, 0.0],
        ]
    )
    np.testing.assert_allclose(Y, by_hand, atol=1e-12)


Y0 = np.arange(8.0).reshape(2, 4) / 4
TH = np.array([2.0, 1.0, 1.0, 1.0])
S = np.array([0.3, -0.2])
J0 = np.array([[1.0, 0.5], [-0.25, 2.0]])
XI = np.array([0.4, 0.1])


@backends
@pytest.mark.parametrize("form", ["ideal", "aux", "proposed"])
def test_controller_forms(robot, form, backend):
    K_s, K_J, K_P = np.array([5.0, 5.0]), np.array([2.0, 2.0]), np.array([1.0, 1.5])
    gains = GainsConfig(K_s=list(K_s), K_J=list(K_J), K_P=list(K_P))
    setup = Setup.of(robot, controller=ControllerConfig(law=form, gains=gains))
    xi_term = {"ideal": None, "aux": "linear", "proposed": "switched"}[form]
    ctrl = build(controller.declare(setup, xi=xi_term), backend)
    inputs = dict(Y=Y0.ravel(), theta_hat=TH, s=S, J=J0.ravel())
    if form != "ideal":
        inputs["xi"] = XI
    context = fixed(ctrl, **inputs)
    base = Y0 @ TH - K_s * S - J0.T @ (K_J * (J0 @ S))
    expected = {
        "ideal": base,
        "aux": base + K_P * XI,
        "proposed": base + K_P * XI * np.array([1.0, -1.0]),
    }[form]
    np.testing.assert_allclose(out(ctrl, context, "tau_star"), expected, atol=1e-12)


@backends
def test_controller_sgn_of_zero_is_zero_and_tanh_variant(robot, backend):
    gains = GainsConfig(K_s=[5.0, 5.0], K_J=[2.0, 2.0], K_P=[1.0, 1.0])
    ctrl = build(
        controller.declare(Setup.of(robot, controller=ControllerConfig(gains=gains))), backend
    )
    s = np.array([0.0, 0.2])
    inputs = dict(Y=np.zeros(8), theta_hat=TH, s=s, J=np.eye(2).ravel(), xi=XI)
    context = fixed(ctrl, **inputs)
    np.testing.assert_allclose(out(ctrl, context, "tau_star"), -5 * s - 2 * s + XI * [0, 1])
    config = ControllerConfig(gains=gains, sign_function="tanh", tanh_epsilon=0.1)
    smooth = build(controller.declare(Setup.of(robot, controller=config)), backend)
    context = fixed(smooth, **inputs)
    np.testing.assert_allclose(
        out(smooth, context, "tau_star"), -7 * s + XI * np.tanh(s / 0.1), atol=1e-14
    )


GAMMA = np.array([10.0, 10.0, 5.0, 1.0])


def theta_estimator(robot, backend, law, time_model=CONTINUOUS):
    config = ControllerConfig(law=law, gains=GainsConfig(Gamma=list(GAMMA), K=100.0))
    initial = InitialConfig(theta_hat=list(TH))
    setup = Setup.of(robot, controller=config, initial=initial, time_model=time_model)
    return build(parameter_estimator.declare(setup, gated=law == "proposed"), backend)


@backends
def test_parameter_estimator_gated_and_plain(robot, backend):
    plain = theta_estimator(robot, backend, "ideal")
    context = fixed(plain, Y=Y0.ravel(), s=S)
    np.testing.assert_allclose(out(plain, context, "theta_hat"), TH)
    np.testing.assert_allclose(derivatives(plain, context), -GAMMA * (Y0.T @ S), atol=1e-14)
    gated = theta_estimator(robot, backend, "proposed")
    context = fixed(gated, Y=Y0.ravel(), s=S, xi=XI)
    np.testing.assert_allclose(
        derivatives(gated, context),
        -np.exp(-100 * np.linalg.norm(XI)) * GAMMA * (Y0.T @ S),
        rtol=1e-12,
        atol=0,
    )


@backends
def test_parameter_estimator_sampled_is_forward_euler(robot, backend):
    est = theta_estimator(robot, backend, "ideal", sampled(0.001))
    context = fixed(est, Y=Y0.ravel(), s=S)
    np.testing.assert_allclose(out(est, context, "theta_hat"), TH)
    after = advanced(est, context, 0.0005)  # the update at t = 0 has happened, the next not
    expected = TH - 0.001 * GAMMA * (Y0.T @ S)
    np.testing.assert_allclose(out(est, after, "theta_hat"), expected, atol=1e-15)
    after = advanced(est, after, 0.0015)  # two updates; the inputs are fixed
    np.testing.assert_allclose(out(est, after, "theta_hat"), TH - 0.002 * GAMMA * (Y0.T @ S))


def delta_estimator(backend, delta0, K_delta=100.0, time_model=CONTINUOUS):
    gains = GainsConfig(Gamma_delta=[1.0, 2.0], K_delta=K_delta)
    config = ControllerConfig(gains=gains, delta_hat_max=0.95)
    initial = InitialConfig(delta_hat=list(delta0))
    setup = Setup.of(controller=config, initial=initial, time_model=time_model)
    return build(fault_estimator.declare(setup), backend)


@backends
def test_fault_estimator_rate_and_projection(backend):
    G = np.array([1.0, 2.0])
    tau = np.array([10.0, -4.0])
    est = delta_estimator(backend, [0.3, 0.3])
    context = fixed(est, tau_cmd=tau, s=S, xi=XI)
    gate = np.exp(-100 * np.linalg.norm(XI))
    np.testing.assert_allclose(derivatives(est, context), -gate * G * tau * S, rtol=1e-12)
    # At the bounds, an outward rate is stopped and an inward one kept.
    at_bounds = delta_estimator(backend, [0.0, 0.95], K_delta=0.0)
    context = fixed(at_bounds, tau_cmd=[1.0, 1.0], s=[1.0, -1.0], xi=[0.0, 0.0])
    np.testing.assert_allclose(derivatives(at_bounds, context), [0.0, 0.0])  # -1 at 0, +2 at max
    context = fixed(at_bounds, tau_cmd=[1.0, 1.0], s=[-1.0, 1.0], xi=[0.0, 0.0])
    np.testing.assert_allclose(derivatives(at_bounds, context), [1.0, -2.0])


@backends
def test_fault_estimator_sampled_update_is_clipped(backend):
    est = delta_estimator(backend, [0.001, 0.9], K_delta=0.0, time_model=sampled(0.01))
    context = fixed(est, tau_cmd=[10.0, -10.0], s=[1.0, 1.0], xi=[0.0, 0.0])
    after = advanced(est, context, 0.005)
    # 0.001 − 0.01·10 clipped to 0; 0.9 + 0.01·2·10 clipped to 0.95.
    np.testing.assert_allclose(out(est, after, "delta_hat"), [0.0, 0.95])


@backends
def test_fault_compensation(robot, backend):
    comp = build(fault_compensation.declare(Setup.of(robot)), backend)
    context = fixed(comp, tau_star=[8.0, -7.0], delta_hat=[0.2, 0.3])
    np.testing.assert_allclose(out(comp, context, "tau_cmd"), [10.0, -10.0], atol=1e-14)


def xi_filter(module, backend, u_max, xi0, time_model=CONTINUOUS):
    config = ControllerConfig(gains=GainsConfig(K_xi=[3.0, 3.0]), nu=1e-3)
    act = ActuatorConfig(u_max=list(u_max))
    initial = InitialConfig(xi=list(xi0))
    setup = Setup.of(controller=config, actuator=act, initial=initial, time_model=time_model)
    return build(module.declare(setup), backend)


@backends
def test_bumpless_transfer_filter(backend):
    f = xi_filter(bumpless_transfer_filter, backend, [25.0, np.inf], XI)
    context = fixed(f, tau_cmd=[-30.0, 1e6])
    np.testing.assert_allclose(derivatives(f, context), -3 * XI + [5.0, 0.0])
    context = fixed(f, tau_cmd=[20.0, -20.0])
    np.testing.assert_allclose(derivatives(f, context), -3 * XI)
    held = xi_filter(bumpless_transfer_filter, backend, [25.0, np.inf], XI, sampled(0.01))
    after = advanced(held, fixed(held, tau_cmd=[-30.0, 1e6]), 0.005)
    np.testing.assert_allclose(out(held, after, "xi"), XI + 0.01 * (-3 * XI + [5.0, 0.0]))


@backends
def test_auxiliary_filter(backend):
    u_max = np.array([25.0, 25.0])
    f = xi_filter(auxiliary_filter, backend, u_max, XI)
    tau = np.array([30.0, -10.0])
    context = fixed(f, tau_cmd=tau, s=S)
    d = np.array([-5.0, 0.0])
    gain = (abs(S @ d) + 0.5 * d @ d) / (XI @ XI)
    np.testing.assert_allclose(derivatives(f, context), -3 * XI - gain * XI + d, atol=1e-12)
    # Inside the ν-ball the filter is frozen: from ξ(0) = 0 it never moves (PAPER.md 4.6).
    frozen = xi_filter(auxiliary_filter, backend, u_max, np.zeros(2))
    context = fixed(frozen, tau_cmd=tau, s=S)
    np.testing.assert_array_equal(derivatives(frozen, context), [0.0, 0.0])


@backends
def test_actuator_saturation_and_fault(backend):
    config = ActuatorConfig(u_max=[25.0, np.inf], delta=[0.2, 0.3])
    act = build(actuator.declare(Setup.of(actuator=config)), backend)
    context = fixed(act, tau_cmd=[40.0, -100.0])
    np.testing.assert_allclose(out(act, context, "tau_applied"), [25.0, -70.0])
    context = fixed(act, tau_cmd=[-10.0, 1.0])
    np.testing.assert_allclose(out(act, context, "tau_applied"), [-8.0, 0.7])


@backends
def test_actuator_fault_onset_switch(backend):
    config = ActuatorConfig(u_max=[25.0, 25.0], delta=[0.2, 0.3], fault_onset=0.25)
    late = build(actuator.declare(Setup.of(actuator=config)), backend)
    context = fixed(late, tau_cmd=[10.0, 30.0])
    np.testing.assert_allclose(out(late, context, "tau_applied"), [10.0, 25.0])  # before onset
    simulator = Simulator(late, context)
    simulator.AdvanceTo(0.2499)
    np.testing.assert_allclose(out(late, context, "tau_applied"), [10.0, 25.0])
    np.testing.assert_array_equal(out(late, context, "fault_active"), [0.0])
    simulator.AdvanceTo(0.2501)
    np.testing.assert_allclose(out(late, context, "tau_applied"), [8.0, 21.0])  # after it
    np.testing.assert_array_equal(out(late, context, "fault_active"), [1.0])
    # The switch is a timed event: the simulator stops exactly at the onset.
    simulator = Simulator(late, fixed(late, tau_cmd=[10.0, 10.0]))
    times = []

    def monitor(c):
        times.append(c.get_time())
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.AdvanceTo(1.0)
    assert 0.25 in times


@backends
def test_lyapunov_monitor(robot, backend):
    Gamma, Gamma_d = np.full(4, 10.0), np.ones(2)
    gains = GainsConfig(Gamma=list(Gamma), Gamma_delta=list(Gamma_d), K=100.0, K_delta=100.0)
    q = np.array([-0.15, 1.5])
    s, th, dh = np.array([0.1, -0.2]), np.array([2.0, 1.0, 1.0, 1.0]), np.array([0.1, 0.05])
    M = robot.mass_matrix(q)
    th_err = th - robot.theta_true
    act = ActuatorConfig(delta=[0.2, 0.3], fault_onset=1.0)
    block = lyapunov_monitor.declare(
        Setup.of(robot, controller=ControllerConfig(gains=gains), actuator=act)
    )
    mon = build(block, backend)
    context = fixed(mon, state=np.r_[q, 0, 0], s=s, theta_hat=th, xi=XI, delta_hat=dh)
    nx = np.linalg.norm(XI)

    def expected(delta):
        d_err = dh - delta
        return (
            0.5 * s @ M @ s
            + 0.5 * np.exp(100 * nx) * th_err @ (th_err / Gamma)
            + 0.5 * np.exp(100 * nx) * d_err @ d_err
            + 0.5 * XI @ XI
        )

    np.testing.assert_allclose(out(mon, context, "V"), [expected([0.0, 0.0])], rtol=1e-12)
    context.SetTime(1.0)  # the fault acts from its onset on
    np.testing.assert_allclose(out(mon, context, "V"), [expected([0.2, 0.3])], rtol=1e-12)
    ideal = Setup.of(robot, controller=ControllerConfig(law="ideal", gains=gains), actuator=act)
    mon = build(lyapunov_monitor.declare(ideal, xi=False, delta=False), backend)
    context = fixed(mon, state=np.r_[q, 0, 0], s=s, theta_hat=th)
    np.testing.assert_allclose(
        out(mon, context, "V"), [0.5 * s @ M @ s + 0.5 * th_err @ (th_err / Gamma)], rtol=1e-12
    )
