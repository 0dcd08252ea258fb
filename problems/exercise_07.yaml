title: "Exercise 7: mass-spring, time-optimal force, stiffness +10 %, computed-force correction"
source: "Chapter 15, Exercise 7 (stands in for Exercise 14.10, which we do not have); model (15.6) with c = 0; CTC (15.34)/(15.44)"
notes:
  - "A time-optimal plan uses the full torque range, so it leaves no margin for feedback: computed torque without a limit exceeds it (see the peak torque), and the saturated law cannot correct fully."
  - "Exercise 14.10 is not available; problems/README.md fixes the stand-in: m x'' + k x = f with m = 1, k = 1, |f| <= 1, rest-to-rest x: 0 -> 0.5."
assumptions:
  - "No damping (c = 0); SI units."
  - "The perturbed plant has k = 1.1 (stiffness +10 %); the controller and the plan use k = 1."
  - "Computed force control uses kP = omega^2, kD = 2 xi omega, omega = 20 rad/s, xi = 1."
robot:
  model: mass_spring_damper
  params: {m: 1.0, c: 0.0, k: 1.0}
  torque_limits: [1.0]
task:
  start: {q: [0.0], qd: [0.0]}
  goal: {q: [0.5], qd: [0.0]}
perturbation:
  params: {k: 1.1}
  description: "stiffness +10 %"
stages:
  optimal: {cubic: true, baselines: [toppra, ruckig]}
  replay: {plant: perturbed}
  track:
    controllers:
      - {name: ctc, law: ctc, omega: 20, xi: 1}
      - {name: ctc_saturated, law: ctc, omega: 20, xi: 1, saturate: true}
chapter:
  misprints:      # the chapter's misprints this problem meets, checked with its own data
    - {check: eq15_41_critical_xi}
