# Paper Fig. 5, the ideal case: law (2) with ideal actuators (no saturation, no fault),
# two-link vertical arm, continuous time, 30 s.
# Parameters of section 4; the choices the paper leaves open are those of satfault_drake/PAPER.md.
name: ideal
description: Law (2) with ideal actuators, no saturation, no fault (paper Fig. 5, ideal case)
robot:
  urdf: package://satfault_drake/models/two_link.urdf
  end_effector_frame: ee
  task_axes: [0, 2]          # world (x, z) = the paper's (x, y)
  regressor: analytic
  plant_time_step: 0.0       # continuous plant
trajectory:                  # X^d = [1.2 + 0.5 sin(0.3t), 1 + 0.3 cos(0.3t)] m
  center: [1.2, 1.0]
  rate: [0.0, 0.0]
  amplitude: [0.5, 0.3]
  frequency: [0.3, 0.3]
  phase: [0.0, 1.5707963267948966]
controller:
  law: ideal
  gains:
    K_s: [5.0, 5.0]
    K_J: [2.0, 2.0]
    lam: [20.0, 20.0]
    Gamma: [10.0, 10.0, 10.0, 10.0]   # not given by the paper (PAPER.md 3)
  qr_ddot: exact             # exact d/dt q̇r (PAPER.md 4.1)
  sign_function: sgn         # the paper's sgn(s) (PAPER.md 4.5)
  tanh_epsilon: 0.01
  delta_hat_max: 0.95        # δ̂ projected onto [0, 0.95] (PAPER.md 4.4)
  nu: 0.001
actuator:
  u_max: [.inf, .inf]       # no saturation
  delta: [0.0, 0.0]
  fault_onset: 0.0
initial:
  q: [-0.15, 1.5]
  v: [0.0, 0.0]
  theta_hat: [2.0, 1.0, 1.0, 1.0]
  delta_hat: [0.0, 0.0]
  xi: [0.0, 0.0]
time_model:
  kind: continuous
  period: 0.001
simulator:
  integration_scheme: runge_kutta3
  accuracy: 1.0e-07
  max_step_size: 0.01
  use_error_control: true
duration: 30.0
log_period: 0.01
