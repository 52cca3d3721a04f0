# The counterpart of iiwa14_proposed_sat_fault.yaml under law (2) (`ideal`: no ξ filter, no
# δ̂, no compensation), with the same arm, path, gains, limits and faults: what the proposed
# law buys on a 7-joint arm.
# Sampled at 1 kHz with a zero-order hold (the rate of the arm's own torque interface): under
# saturation law (2) bangs every joint between ±ū, and the continuous loop is so stiff that
# 0.3 s took over 2 minutes of wall time; sampled, the plant is integrated between samples
# under a held torque.
# It does not track: the torques bang between ±ū on every joint, Θ̂ winds up (‖Θ̂‖ ≈ 1.0e6 from
# t = 2 s) and over 30 s the run stops as `diverged` at t = 2.75 s (an entry of Θ̂ past
# limits.max_estimate = 1e6). So the run is 2.5 s long, up to just before that: mean ‖e‖ over
# its last second 1.11 m.
name: iiwa14_law2_sat_fault
description: KUKA iiwa 14 (7 joints), law (2) under the same saturation and faults
robot:
  urdf: package://satfault_drake/models/iiwa14.urdf
  end_effector_frame: iiwa_link_ee
  task_axes: [0, 1, 2]
  regressor: from_urdf
  base_link: iiwa_link_0
  actuate: all_joints
# The Python blocks, whose golden this is: the run is chaotic (the torques bang between ±ū and
# Θ̂ winds up), a rounding-level difference, such as the C++ backends' order of operations,
# grows to 1e-2 rad within 0.3 s.
backend: python
trajectory:
  center: [0.6848, 0.0964, 0.4924]
  rate: [0.0, 0.0, 0.0]
  amplitude: [0.1, 0.1, 0.05]
  frequency: [0.5, 0.5, 0.5]
  phase: [0.0, 1.5707963267948966, 0.0]
controller:
  law: ideal
  gains:
    K_s: [20.0, 20.0, 10.0, 10.0, 1.5, 1.5, 0.2]
    K_J: [2.0, 2.0, 2.0]
    lam: [20.0, 20.0, 20.0]
    Gamma: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0]
  qr_ddot: exact
actuator:
  u_max: [80.0, 85.0, 40.0, 35.0, 10.0, 2.0, 3.0]
  delta: [0.0, 0.2, 0.0, 0.3, 0.0, 0.0, 0.0]
  fault_onset: 0.0
initial:
  q: [0.3, 0.7, 0.0, -1.3, 0.0, 0.9, 0.0]
  v: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  theta_hat: [0.04727, 0.001524, 4.596, 1.761, 1.77, -8.992e-05, -6.401e-05, -0.01259, -0.0112, 0.01984, 0.02496, 0.009596, 1.877, 0.594, 0.5983, -0.006378, 0.00028, 0.05822, 0.006035, 0.008587, -5.88e-06, -2.128e-05, -0.004345, 0.09782, 0.01075, 0.01347, -3.456e-07, 0.0, 0.0008]
  delta_hat: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  xi: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
time_model:
  kind: sampled
  period: 0.001
simulator:
  integration_scheme: runge_kutta3
  accuracy: 1.0e-07
  max_step_size: 0.001
  use_error_control: true
duration: 2.5
log_period: 0.01

