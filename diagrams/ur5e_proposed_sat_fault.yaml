# A 6-joint Universal Robots UR5e (models/ur5e.urdf: the maker's kinematics and inertial
# parameters, cited there) under the proposed law (15)-(21) with saturation and a partial loss
# of effectiveness on two joints. The URDF is a ROS-style description: its root is free and it
# has no transmissions, so base_link welds it and actuate: all_joints adds the actuators.
# Task: the tool flange's position, p = 3 < n = 6, q̇r = J⁺(Ẋ^d − λe), J⁺ = Jᵀ(JJᵀ)⁻¹, the
# exact q̈r. The regressor is the Newton–Euler one (30 base parameters, rnea_regressor.py),
# staged per link for the C++ backends (rnea_symbolic.py).
# Backend symbolic, the default: the composed diagram, every block its own C++ system, which
# evaluates its expressions node by node (slower per evaluation than the Python blocks'
# numpy: docs/performance.md); --set backend=compiled (or fastest, or a sweep's set:) runs
# the 30 s in seconds, the same expressions compiled.
# ū: the datasheet's 150/28 N·m lowered so that the start saturates on joints 1, 3 and 4
# (|τ_applied| reaches 10, 35 and 4 N·m in the first 0.3 s) while gravity along the path
# stays within (1 − δ)ū (joint 2 needs up to 46 N·m, joint 3 up to 23).
# K_s: large on the heavy proximal joints (it damps the null-space motion, which the law
# does not steer), small on the wrist, whose inertia (down to 2.6e-4 kg·m² about joint 6)
# would make K_s/M stiff for the integrator; condition (20) K_s > I is broken on joints 5-6
# (a warning; the tool point does not move with joint 6 at all).
# Θ̂(0) = 0.8 Θ (rounded), a 20 % error on every base parameter.
# X^d = X(0) + [0.05, 0, 0.1] m + [0.1 sin(0.5t), 0.1 (cos(0.5t) − 1), 0.05 sin(0.5t)] m:
# the start is 0.11 m off the path.
name: ur5e_proposed_sat_fault
description: UR5e (6 joints), proposed law, saturation on three joints at the start, 20 % and 30 % faults on joints 2-3
robot:
  urdf: package://satfault_drake/models/ur5e.urdf
  end_effector_frame: tool0
  task_axes: [0, 1, 2]
  regressor: from_urdf
  base_link: base_link
  actuate: all_joints
backend: symbolic
trajectory:
  center: [0.6132, 0.2138, 0.4743]
  rate: [0.0, 0.0, 0.0]
  amplitude: [0.1, 0.1, 0.05]
  frequency: [0.5, 0.5, 0.5]
  phase: [0.0, 1.5707963267948966, 0.0]
controller:
  law: proposed
  gains:
    K_s: [20.0, 20.0, 10.0, 1.5, 0.5, 0.05]
    K_J: [2.0, 2.0, 2.0]
    K_P: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    K_xi: [3.0, 3.0, 3.0, 3.0, 3.0, 3.0]
    lam: [20.0, 20.0, 20.0]
    Gamma: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0]
    Gamma_delta: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    K: 100.0
    K_delta: 100.0
  qr_ddot: exact
actuator:
  u_max: [10.0, 80.0, 35.0, 4.0, 5.0, 3.0]
  delta: [0.0, 0.2, 0.3, 0.0, 0.0, 0.0]
  fault_onset: 0.0
initial:
  q: [0.3, -1.2, 1.4, -1.7, -1.57, 0.0]
  v: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  theta_hat: [2.111, -3.369, -1.396, 1.407, -4.32e-05, 0.3176, -1.448e-06, -1.504, -0.5669, 0.5698, -1.092e-05, 0.1419, -5.28e-06, -0.1488, 0.01425, 0.01502, 3.504e-06, -2.256e-06, -0.0001135, 0.04574, 0.003571, 0.004281, 3.552e-06, 2.192e-06, 7.097e-05, -1.712e-06, 0.000206, 4.8e-08, -1.36e-07, -7.36e-07]
  delta_hat: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  xi: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
duration: 30.0
log_period: 0.01

