# Law (2) on the Touch as the device runs it (Fig. 6): diagrams/touch_law2_saturation.yaml with
# the device's three effects on (satfault_drake/systems/sensing.py, joint_friction.py,
# actuation.py). Values, and where each comes from:
#   sensing.counts_per_revolution 15 420 per joint: DERIVED, not published per joint. The
#     Geomagic Touch's spec sheet gives a nominal position resolution of about 0.055 mm
#     (> 450 dpi) at the stylus (not verified against a stored copy here); over the 0.135 m
#     links of models/touch.urdf that is 0.055e-3 / 0.135 = 4.07e-4 rad, 2π / 4.07e-4 = 15 420.
#   sensing.cutoff_hz 50, order 2: an ESTIMATE, a usual choice for a velocity filter at a
#     1 kHz servo loop (the paper does not say how its q̇ was obtained).
#   friction: ESTIMATES (no published identification of the Touch's joint friction could be
#     verified). Coulomb 10 mN·m per joint is of the order of the spec sheet's backdrive
#     friction (< 0.26 N at the stylus, times a 0.05-0.13 m lever); viscous 1e-4 N·m·s/rad;
#     the tanh regularization v_s = 0.02 rad/s (the path moves the joints at about 1e-2 rad/s;
#     a smaller v_s makes the friction slope F_c/v_s stiff for the integrator: at 5e-3 the
#     first 0.3 s took 4.3 times the integrator steps of a run without Coulomb friction).
#   duration 15 s (the source's 30 s): the metrics average over the last 5 s.
#   actuation: one servo period of computation delay (the device's read-compute-write loop),
#     and a 12-bit DAC over ±ū: ESTIMATES (the device's motor amplifier is not documented).
#
# From the source scenario:
# The experiment of the paper's section 5 in simulation (Fig. 6): a PHANToM Omni / Geomagic
# Touch (models/touch.urdf) under law (2) with saturation and no fault, the controller
# sampled at 1 kHz (the device's servo loop) with a zero-order hold.
#
# Units: SI throughout (m, rad, s, N·m). The paper's gains are in its units, mm and mN·m
# (PAPER.md 6), with masses in kg; they convert as
#   K_s     [mN·m·s/rad]                   x 1e-3 -> diag{100, 30, 30} = [0.1, 0.03, 0.03]
#   K_J     [mN·m·s/mm²] (Jᵀ K_J J s)      x 1e3  -> 0.01 = 10 N·s/m
#   λ [1/s], K_ξ [1/s], K_P [-]            unchanged: 1, 3, 1
#   K, K_δ  [1/(mN·m)] (exp(−K‖ξ‖))        x 1e3  -> 1000 per N·m
#   Γ_δ     [1/(mN·m·rad)] (δ̂̇ = −Γ_δ τᵖ⊙s) x 1e3  -> 1000
#   Γ: Θ̂̇ = −Γ Yᵀs with YΘ a torque, so Γ_SI = Γ_paper · 1e3 / k², k = Θ_paper / Θ_SI:
#     k = 1e6 for a parameter in kg·m² (kg·mm²), 1e3 for one in kg·m (kg·mm). Γ = I gives
#     1e-9 on the five inertia-type and 1e-3 on the two first-moment parameters of the URDF's
#     regressor (7 base parameters; the paper's own Θ has 8, PAPER.md 4.8).
#     (Read with the consistent mass unit of {mm, mN·m, s}, 1e3 kg, the same Γ = I would be
#     1e-3 and 1e3: Θ̂ then leaps to 100 times its true value within 0.2 s and the arm is lost,
#     so the paper's masses are read as kg.)
#   ū = [350, 150, 75] mN·m = [0.35, 0.15, 0.075] N·m; δ = 0 (Fig. 6); K_P, K_ξ, K, K_δ, Γ_δ are unused by law (2).
# X^d(t) = [0, −40, −110] mm + [0, 1, 1]·t mm/s in the paper's (x, y, z), y up: the URDF's
# world is z up, so task_axes [0, 2, 1] orders the world axes as the paper's. The start is
# 7 mm off X^d(0), at X(0) = [0, −45, −105] mm.
name: touch_law2_hardware
description: Touch (3 DOF), law (2) with encoders, velocity filter, friction, delay and DAC, 1 kHz (Fig. 6)
robot:
  urdf: package://satfault_drake/models/touch.urdf
  end_effector_frame: ee
  task_axes: [0, 2, 1]       # the paper's (x, y, z) = world (x, z, y)
  regressor: from_urdf
  plant_time_step: 0.0       # continuous plant
trajectory:
  center: [0.0, -0.040, -0.110]
  rate: [0.0, 0.001, 0.001]
  amplitude: [0.0, 0.0, 0.0]
  frequency: [0.0, 0.0, 0.0]
  phase: [0.0, 0.0, 0.0]
controller:
  law: ideal
  gains:
    K_s: [0.1, 0.03, 0.03]
    K_J: [10.0, 10.0, 10.0]
    lam: [1.0, 1.0, 1.0]
    Gamma: [1.0e-9, 1.0e-9, 1.0e-9, 1.0e-9, 1.0e-9, 0.001, 0.001]
  qr_ddot: exact
  sign_function: sgn
  tanh_epsilon: 0.01
  delta_hat_max: 0.95
  nu: 0.001
actuator:
  u_max: [0.35, 0.15, 0.075]
  delta: [0.0, 0.0, 0.0]
  fault_onset: 0.0
initial:
  q: [0.0, -0.5769856400, -0.0865276900]   # X(0) = [0, −45, −105] mm
  v: [0.0, 0.0, 0.0]
  # Θ̂(0) = 1.3 Θ, a 30 % error on every parameter (the paper's Θ̃(0) is for its own
  # 8-parameter model, PAPER.md 4.8). With Θ̂(0) = 0 the gravity load is unknown at the start,
  # the first-moment estimates adapt at Γ = 1e-3 (and stop while ξ ≠ 0), and the arm sags by
  # 27 mm within 2 s, the shoulder banging between ±ū.
  theta_hat: [-0.000423, 0.00146, 0.000621, 0.000425, 0.001461, 0.011846, -0.00455]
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
duration: 15.0
log_period: 0.01
sensing:
  counts_per_revolution: [15420.0, 15420.0, 15420.0]   # derived (see the top)
  velocity: difference
  cutoff_hz: 50.0            # estimate
  order: 2
friction:
  viscous: [1.0e-4, 1.0e-4, 1.0e-4]    # N·m·s/rad, estimate
  coulomb: [0.01, 0.01, 0.01]          # N·m, estimate
  velocity_scale: 0.02                 # rad/s
actuation:
  delay_periods: 1
  dac_bits: 12               # estimate
