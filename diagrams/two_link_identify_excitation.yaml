# An exciting trajectory for identifying the two-link arm's parameters from its own log
# (`satfault identify`, satfault_drake/identify.py): X^d is a finite Fourier series, the
# excitation of identification practice (Swevers, Ganseman, Tükel, De Schutter & Van Brussel,
# "Optimal robot excitation and identification", IEEE Trans. Robot. Autom. 13(5), 1997),
# here in task space: base frequency ω_f = 2π/5 rad/s (period 5 s) and its harmonics 2ω_f and
# 3ω_f on both axes, phases spread so that the joints' velocities and accelerations are not
# proportional. Law (2) with ideal actuators (no saturation, no fault), so the arm follows it
# and the logged τ_applied is the torque the arm received. Θ̂ adapts as in the paper's runs; the
# identification uses only the log's q, q̇ and τ_applied, not Θ̂.
name: two_link_identify_excitation
description: Two-link arm, law (2), ideal actuators, X^d a 3-harmonic Fourier series (identification)
robot:
  urdf: package://satfault_drake/models/two_link.urdf
  end_effector_frame: ee
  task_axes: [0, 2]          # world (x, z) = the paper's (x, y)
  regressor: analytic
  plant_time_step: 0.0       # continuous plant
trajectory:                  # X^d = c + Σ_l a_l ⊙ sin(l ω_f t + φ_l), l = 1, 2, 3 [m]
  center: [1.2, 1.0]
  rate: [0.0, 0.0]
  amplitude: [0.30, 0.25]    # l = 1
  frequency: [1.2566370614359172, 1.2566370614359172]
  phase: [0.0, 1.5707963267948966]
  harmonics:
    - {amplitude: [0.15, 0.12], frequency: [2.5132741228718345, 2.5132741228718345], phase: [0.7, 2.1]}
    - {amplitude: [0.08, 0.07], frequency: [3.7699111843077517, 3.7699111843077517], phase: [1.9, 0.4]}
controller:
  law: ideal
  gains:
    K_s: [5.0, 5.0]
    K_J: [2.0, 2.0]
    lam: [20.0, 20.0]
    Gamma: [10.0, 10.0, 10.0, 10.0]
  qr_ddot: exact
  sign_function: sgn
  tanh_epsilon: 0.01
  delta_hat_max: 0.95
  nu: 0.001
actuator:
  u_max: [.inf, .inf]        # no saturation: the arm follows X^d
  delta: [0.0, 0.0]
  fault_onset: 0.0
initial:
  q: [-0.0088855700, 1.6709543700]   # the end effector on X^d(0) = [1.3723, 1.3808] m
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
duration: 15.0               # three periods of the base frequency
log_period: 0.01
