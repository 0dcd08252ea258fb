title: "Exercise 6: one-link manipulator, time-optimal motion, open-loop drift and computed-torque correction"
source: "Chapter 15, Exercise 6; Fig. 15.6; eq. (15.100) with c = 0; CTC law (15.34) with gains (15.40)-(15.41)"
notes:
  - "A time-optimal plan uses the full torque range, so it leaves no margin for feedback: computed torque without a limit exceeds it (see the peak torque), and the saturated law cannot correct fully."
  - "The arm is the inverted pendulum of Fig. 15.6: theta is measured from the upward vertical, so gravity pulls away from theta = 0."
  - "With m l^2 = 1 and c = 0 the modified PD law (15.97) coincides term by term with computed torque (15.34), so their rows agree to all digits."
  - "Time-optimal means minimum time under |Q| <= 120 N m on a free path (not a fixed geometric path)."
assumptions:
  - "Point mass m at distance l from the joint (D = m l^2), no joint friction (c = 0), g = 9.81 m/s^2."
  - "Rest-to-rest: zero joint velocity at the start and at the goal."
  - "The perturbed plant differs only in its mass (1.01 kg); the controller and the plan use the nominal model (m = 1 kg)."
  - "Computed torque uses kP = omega^2, kD = 2 xi omega with omega = 20 rad/s, xi = 1 (critical damping)."
robot:
  model: inverted_pendulum
  params: {m: 1.0, l: 1.0, c: 0.0, g: 9.81}
  torque_limits: [120]
task:
  start: {q: ["45 deg"], qd: [0]}
  goal: {q: ["-45 deg"], qd: [0]}
perturbation:
  params: {m: 1.01}
  description: "mass +1 %"
stages:
  # margin_tradeoff: re-plan with (1 - m) x limits, track each plan with the saturated law (full limits)
  optimal: {cubic: true, baselines: [toppra, ruckig],
            margin_tradeoff: {margins: [0, 0.02, 0.05, 0.1, 0.2], controller: ctc_saturated}}
  replay: {plant: perturbed}
  track:
    controllers:
      - {name: ctc, law: ctc, omega: 20, xi: 1}
      - {name: ctc_saturated, law: ctc, omega: 20, xi: 1, saturate: true}
      - {name: modified_pd, law: modified_pd, omega: 20, xi: 1}
      - {name: pid, law: pid, kP: 400, kD: 40, kI: 1000}
      - {name: qp, law: qp, omega: 20, xi: 1}
chapter:
  misprints:      # the chapter's misprints this problem meets, checked with its own data
    - {check: eq15_100_damping_sign, args: {c: 0.1}}
    - {check: eq15_41_critical_xi}
