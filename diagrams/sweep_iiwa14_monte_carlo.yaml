# A Monte Carlo study of the KUKA iiwa 14 (7 joints) under saturation and partial loss of
# effectiveness: the paper's three laws side by side at the same 1,000 random points, 10 s
# each, classified (tracks, saturated_throughout, diverged, stopped, misses); docs/sweeps.md.
#   satfault sweep sweep_iiwa14_monte_carlo --out runs/iiwa14_mc --workers 2
#   satfault sweep sweep_iiwa14_monte_carlo --samples 64 --out runs/iiwa14_mc64   # its first 64
# The scenarios' ū and δ are drawn on the two joints they load (joint 2, gravity-loaded, and
# joint 4, saturated at the start); the other joints keep the scenarios' limits and no fault.
# Law (6) is law (2)'s scenario (the same 1 kHz sampled loop) with the auxiliary filter (5):
# from ξ(0) = 0 the filter never leaves 0 (PAPER.md 4.6), so its runs are law (2)'s.
name: iiwa14_monte_carlo
description: iiwa 14 Monte Carlo, 1,000 random masses, faults, limits and fault onsets, the three laws
scenarios: [iiwa14_proposed_sat_fault.yaml, iiwa14_law2_sat_fault.yaml]
variants:
  - name: iiwa14_law6_sat_fault
    scenario: iiwa14_law2_sat_fault.yaml
    set:
      - controller.law=aux
      - "controller.gains.K_P=[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]"
      - "controller.gains.K_xi=[3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0]"
# The compiled backend where a C compiler is found, else one line and the fused one.
set: ["duration=10", "backend=fastest", "limits.max_wall_time=300"]
mode: random
samples: 1000
seed: 30
axes:
  - {field: robot.mass_scale, uniform: [0.7, 1.3]}
  - {field: "actuator.delta[1]", uniform: [0.0, 0.5]}
  - {field: "actuator.delta[3]", uniform: [0.0, 0.5]}
  - {field: "actuator.u_max[1]", uniform: [50.0, 150.0]}
  - {field: "actuator.u_max[3]", uniform: [15.0, 60.0]}
  - {field: actuator.fault_onset, uniform: [0.0, 5.0]}
metric: mean_e_tail
classify:
  tracks_below: 1.0e-3       # m, mean ‖e‖ over the last 3.3 s of the 10 s
  saturated_fraction: 1.0    # an actuator at ±ū at every log sample of that window
  growth_above: 2.0          # mean ‖e‖ over its second half > 2x its first half
