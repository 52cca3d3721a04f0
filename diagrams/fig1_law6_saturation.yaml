# Paper Figs. 1-2: the prior law (5)-(6) under saturation (ū = 25 N·m), no fault,
# two-link vertical arm, continuous time, 30 s.
# Parameters of section 4; the choices the paper leaves open are those of satfault_drake/PAPER.md.
name: fig1_law6_saturation
description: Prior law (5)-(6) under saturation ū = 25 N·m, no fault (paper Figs. 1 and 2)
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
  law: aux
  gains:
    K_s: [5.0, 5.0]
    K_J: [2.0, 2.0]
    K_P: [1.0, 1.0]
    K_xi: [3.0, 3.0]
    lam: [20.0, 20.0]
    Gamma: [10.0, 10.0, 10.0, 10.0]   # not given by the paper (PAPER.md 3)
  qr_ddot: exact             # exact d/dt q̇r (PAPER.md 4.1)
  sign_function: sgn         # the paper's sgn(s) (PAPER.md 4.5)
  tanh_epsilon: 0.01
  delta_hat_max: 0.95        # δ̂ projected onto [0, 0.95] (PAPER.md 4.4)
  nu: 0.001
actuator:
  u_max: [25.0, 25.0]        # N·m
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
  # Once Θ̂ winds up, the loop's largest eigenvalue is about -2.4e4 /s (on q̇), and RK3 is
  # stable for steps up to about 2.5/2.4e4 = 1.05e-4 s: capped there, the steps stop growing
  # past it to be rejected. Over the 30 s: 952 437 evaluations instead of 991 422, and
  # max|Δq| against accuracy 1e-10 3.8e-7 instead of 7.4e-7 rad (README, Performance).
  max_step_size: 1.0e-4
  use_error_control: true
duration: 30.0
log_period: 0.01
