title: "Exercise 5: expanded control equations of the 2R arm under (15.67)-(15.68)"
source: "Chapter 15, Exercise 5 and Example 394; model (15.55)-(15.64) with its misprints corrected; law (15.67)-(15.68)"
notes:
  - "The expansion is derived symbolically (sympy, Lagrange) and evaluated at the sample state; tests compare it with Pinocchio's RNEA, which computes D U + C qd + G directly."
  - "The law Q = D(q)(qdd_d - kD ed - kP e) + H + G of the exercise is (15.67)-(15.68) with kP = k^2, kD = 2k."
assumptions:
  - "Example 394's massive links: m1 = m2 = 1 kg, l1 = l2 = 1 m, centres at r1 = r2 = 0.5 m, central inertias I1 = I2 = 1/12 kg m^2 (uniform rods), g = 9.81 m/s^2 along -y."
  - "Sample: q = (0.3, -0.5) rad, qd = (0.2, 0.4) rad/s, qdd_d = (1, -1) rad/s^2, e = (0.01, -0.02) rad, ed = (0.05, 0.03) rad/s, k = 10 1/s."
robot:
  model: planar_2r
  params: {m1: 1, m2: 1, l1: 1, l2: 1, r1: 0.5, r2: 0.5, I1: 0.0833333333333333333, I2: 0.0833333333333333333}
stages:
  analysis:
    - {kind: control_law, q: [0.3, -0.5], qd: [0.2, 0.4], qdd_d: [1, -1], e: [0.01, -0.02], ed: [0.05, 0.03], k: 10}
chapter:
  misprints:      # the chapter's misprints this problem meets, checked with its own data
    - {check: ex394_D11, args: {q: [0.3, -0.5]}}
    - {check: ex394_D22, args: {q: [0.3, -0.5], m2_probe: 2.0}}
    - {check: ex394_C12_C21, args: {q: [0.3, -0.5], qd: [0.2, 0.4]}}
