# A 7-joint KUKA LBR iiwa 14 (models/iiwa14.urdf: Drake's iiwa14 model's kinematics and
# inertias, KUKA's datasheet torque limits, cited there) under the proposed law (15)-(21)
# with saturation and a partial loss of effectiveness on two joints. The URDF's root is free
# and it has no transmissions: base_link welds it, actuate: all_joints adds the actuators.
# Task: the flange's position, p = 3 < n = 7 (a 4-dimensional null space the law damps
# through K_s but does not steer), J⁺ = Jᵀ(JJᵀ)⁻¹, the exact q̈r. Regressor: Newton–Euler,
# 29 base parameters, staged per link for the C++ backends.
# Backend symbolic, the default: the composed diagram, every block its own C++ system, which
# evaluates its expressions node by node (slower per evaluation than the Python blocks'
# numpy: docs/performance.md); --set backend=compiled (or fastest, or a sweep's set:) runs
# the 30 s in seconds, the same expressions compiled.
# ū: the datasheet's 320/176/110/40 N·m lowered so that the start saturates on joints 4
# and 6 (35 and 2 N·m in the first 0.3 s) while gravity along the path stays within
# (1 − δ)ū (joint 2 needs up to 67 N·m of its 0.8 · 85, joint 4 up to 25 of 0.7 · 35).
# K_s: large on the heavy joints 1-4, small on joint 7 (inertia 1e-3 kg·m²: a large K_s/M
# is stiff for the integrator); condition (20) is broken on joint 7 (a warning).
# Θ̂(0) = 0.8 Θ (rounded). X^d as in ur5e_proposed_sat_fault.yaml: 0.11 m off at the start.
name: iiwa14_proposed_sat_fault
description: KUKA iiwa 14 (7 joints), proposed law, saturation on two joints at the start, 20 % and 30 % faults on joints 2 and 4
robot:
  urdf: package://satfault_drake/models/iiwa14.urdf
  end_effector_frame: iiwa_link_ee
  task_axes: [0, 1, 2]
  regressor: from_urdf
  base_link: iiwa_link_0
  actuate: all_joints
backend: symbolic
trajectory:
  center: [0.6848, 0.0964, 0.4924]
  rate: [0.0, 0.0, 0.0]
  amplitude: [0.1, 0.1, 0.05]
  frequency: [0.5, 0.5, 0.5]
  phase: [0.0, 1.5707963267948966, 0.0]
controller:
  law: proposed
  gains:
    K_s: [20.0, 20.0, 10.0, 10.0, 1.5, 1.5, 0.2]
    K_J: [2.0, 2.0, 2.0]
    K_P: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    K_xi: [3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0]
    lam: [20.0, 20.0, 20.0]
    Gamma: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0]
    Gamma_delta: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    K: 100.0
    K_delta: 100.0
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
duration: 30.0
log_period: 0.01

