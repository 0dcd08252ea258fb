title: "Example 394: control law (15.67)-(15.68) of a 2R arm with massive links"
source: "Chapter 15, Example 394; model (15.55)-(15.64) with its misprints corrected; law (15.67)-(15.69); error equation (15.70)"
notes:
  - "(15.67)-(15.68) is computed torque with kP = k^2, kD = 2k: each joint's error obeys e'' + 2k e' + k^2 e = 0, so e_i(t) = e_i(0) (1 + k t) exp(-k t) from rest."
  - "The misprints of (15.56), (15.58) and (15.60)-(15.61) are detected against Pinocchio and listed below; the model used is the corrected one."
  - "The text gives no task; we track a cubic (0, 0) -> (90 deg, -45 deg) in 2 s from an initial error of (0.05, -0.05) rad."
assumptions:
  - "m1 = m2 = 1 kg, l1 = l2 = 1 m, r1 = r2 = 0.5 m, I1 = I2 = 1/12 kg m^2 (uniform rods), g = 9.81 m/s^2 along -y; k = 10 1/s."
  - "Plant = model (the example's premise)."
robot:
  model: planar_2r
  params: {m1: 1, m2: 1, l1: 1, l2: 1, r1: 0.5, r2: 0.5, I1: 0.0833333333333333333, I2: 0.0833333333333333333}
task:
  start: {q: [0, 0], qd: [0, 0]}
  goal: {q: ["90 deg", "-45 deg"], qd: [0, 0]}
stages:
  reference: {kind: cubic, duration: 2.0}
  track:
    plant: nominal
    initial_error: [0.05, -0.05]
    controllers:
      - {name: law_15_67, law: ctc, omega: 10, xi: 1}
  analysis:
    - {kind: error_dynamics, kP: [100, 100], kD: [20, 20]}
chapter:
  misprints:      # the chapter's misprints this problem meets, checked with its own data
    - {check: ex394_D11, args: {q: [0.3, -0.5]}}
    - {check: ex394_D22, args: {q: [0.3, -0.5], m2_probe: 2.0}}
    - {check: ex394_C12_C21, args: {q: [0.3, -0.5], qd: [0.2, 0.4]}}
    - {check: eq15_41_critical_xi}
