# An exciting trajectory for identifying the Touch's parameters from its own log (`satfault
# identify`, satfault_drake/identify.py), the masses and inertias no public source gives for
# the device (models/touch.urdf holds estimates). X^d is a finite Fourier series, the
# excitation of identification practice (Swevers, Ganseman, Tükel, De Schutter & Van Brussel,
# "Optimal robot excitation and identification", IEEE Trans. Robot. Autom. 13(5), 1997), here
# in task space: base frequency ω_f = 2π/5 rad/s (period 5 s) and its harmonics 2ω_f, 3ω_f on
# the three axes (X^d within −5.0…+3.5 cm of its centre in x, −2.5…+3.8 cm in y and z), phases spread so that the three
# joints move independently. Along X^d (inverse kinematics every 0.05 s) the joints stay inside
# the URDF's limits (waist ±0.98 rad, shoulder [−1.75, 0], elbow [−1.25, 0.81]): waist
# [−0.35, 0.41], shoulder [−0.53, −0.05], elbow [−0.15, 0.55] rad, cond J ≤ 4.5.
# Law (2), ideal actuators (no saturation, no fault), so the arm follows X^d and the logged
# τ_applied is the torque the arm received; Θ̂(0) = Θ (the URDF's values) and a small Γ, so the
# feedforward is right from the start. Sampled at 1 kHz and logged at 1 kHz, as the device's
# servo loop records its encoders and commands. Units and the conversion of the paper's
# gains: diagrams/touch_law2_saturation.yaml; λ = 10 /s here (1 /s there) to follow the faster path.
# X^d(t) in the paper's (x, y, z), y up: task_axes [0, 2, 1].
name: touch_identify_excitation
description: Touch (3 DOF), law (2), ideal actuators, 1 kHz, X^d a 3-harmonic Fourier series (identification)
robot:
  urdf: package://satfault_drake/models/touch.urdf
  end_effector_frame: ee
  task_axes: [0, 2, 1]       # the paper's (x, y, z) = world (x, z, y)
  regressor: from_urdf
  plant_time_step: 0.0       # continuous plant
trajectory:                  # X^d = c + Σ_l a_l ⊙ sin(l ω_f t + φ_l), l = 1, 2, 3 [m]
  center: [0.0, -0.040, -0.030]   # 10.5 cm in front of the waist axis: waist within ±0.41 rad
  rate: [0.0, 0.0, 0.0]
  amplitude: [0.040, 0.025, 0.025]   # l = 1
  frequency: [1.2566370614359172, 1.2566370614359172, 1.2566370614359172]
  phase: [0.0, 1.0, 2.0]
  harmonics:
    - amplitude: [0.015, 0.012, 0.012]
      frequency: [2.5132741228718345, 2.5132741228718345, 2.5132741228718345]
      phase: [1.5, 0.3, 2.6]
    - amplitude: [0.008, 0.006, 0.006]
      frequency: [3.7699111843077517, 3.7699111843077517, 3.7699111843077517]
      phase: [0.5, 2.2, 1.2]
controller:
  law: ideal
  gains:
    K_s: [0.1, 0.03, 0.03]
    K_J: [10.0, 10.0, 10.0]
    lam: [10.0, 10.0, 10.0]
    Gamma: [1.0e-9, 1.0e-9, 1.0e-9, 1.0e-9, 1.0e-9, 0.001, 0.001]
  qr_ddot: exact
  sign_function: sgn
  tanh_epsilon: 0.01
  delta_hat_max: 0.95
  nu: 0.001
actuator:
  u_max: [.inf, .inf, .inf]  # no saturation: the arm follows X^d
  delta: [0.0, 0.0, 0.0]
  fault_onset: 0.0
initial:
  q: [-0.1339344900, -0.0794041700, 0.1253223500]   # on X^d(0) = [18.8, -10.6, 4.5] mm
  v: [0.0, 0.0, 0.0]
  theta_hat: [-0.00032567, 0.00112287, 0.00047767, 0.00032667, 0.00112388, 0.0091125, -0.0035]
  delta_hat: [0.0, 0.0, 0.0]
  xi: [0.0, 0.0, 0.0]
time_model:
  kind: sampled
  period: 0.001              # the device's 1 kHz servo loop
simulator:
  integration_scheme: runge_kutta3
  accuracy: 1.0e-07
  max_step_size: 0.001
  use_error_control: true
duration: 15.0               # three periods of the base frequency
log_period: 0.001            # every servo sample, as the device records it
