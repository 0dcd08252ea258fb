title: "Example 395: linearised pendulum at 90 deg and PID control about it"
source: "Chapter 15, Example 395; model (15.80), state form (15.83)-(15.84), linearisation (15.85)-(15.90), PID law (15.91)-(15.92)"
notes:
  - "Linearised by CasADi automatic differentiation at x = (pi/2, 0), Q_c = m g l (15.86)-(15.87): the gravity entry is -m g l cos(pi/2) / I = 0 and the damping entry -c/I; the chapter prints -49.05 (the value at theta = 0) and -c (misprints)."
  - "PID gains from pole placement on the linear model I e'' + c e' = dQ (zero gravity stiffness at 90 deg), poles as in Exercise 3: xi = 0.7, omega = 10, beta = 20: kP = I (w^2 + 2 xi w beta) = 26.6, kD = I (2 xi w + beta) - c = 2.37, kI = I w^2 beta = 140."
  - "(15.91) prints + kI int(e); with e = q - q_d the integral must act with the sign of the proportional term, so the law is Q = Q_c - kD e' - kP e - kI int(e)."
assumptions:
  - "m = 1 kg, l = 0.35 m, I = 0.07 kg m^2, c = 0.01 N m s/rad, g = 9.81 m/s^2 (15.88); the arm starts 0.1 rad below 90 deg, at rest."
robot:
  model: pendulum
  params: {m: 1.0, l: 0.35, I: 0.07, c: 0.01, g: 9.81}
task:
  start: {q: [1.4707963267948966], qd: [0]}
  goal: {q: ["pi/2"], qd: [0]}
stages:
  reference:
    kind: setpoints
    setpoints:
      - {q: ["pi/2"], until: 3.0}
  track:
    plant: nominal
    controllers:
      - {name: pid, law: pid, kP: 26.6, kD: 2.37, kI: 140}
  analysis:
    - {kind: linearize, system: robot, x0: ["pi/2", 0], u0: [3.4335]}
    - {kind: pid_pole_placement, m: 0.07, c: 0.01, k: 0, xi: 0.7, omega: 10, beta: 20}
chapter:
  misprints:      # the chapter's misprints this problem meets, checked with its own data
    - {check: ex395_jacobian}
    - {check: eq15_91_integral_sign}
