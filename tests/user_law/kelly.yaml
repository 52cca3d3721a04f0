# The paper's two-link arm under a user's law (tests/user_law/kelly_law.py), named by its import
# path: saturated task-space PD with adaptive gravity compensation, the paper's saturation and
# fault, from the paper's start.
name: kelly_two_link
description: "a user's law by its import path: saturated PD + adaptive gravity (Kelly et al. 1996)"
controller:
  law: kelly_law:KELLY
  gains:
    K_p: [20.0, 20.0]
    K_v: [8.0, 8.0]
    Gamma: [1.0, 1.0, 1.0, 1.0]
    lam: [20.0, 20.0]
    epsilon: 1.0
actuator:
  u_max: [25.0, 25.0]
  delta: [0.2, 0.3]
duration: 2.0
