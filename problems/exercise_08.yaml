title: "Exercise 8: 2R planar arm, time-optimal torques, masses +10 %, computed-torque correction"
source: "Chapter 15, Exercise 8 (stands in for Exercise 13.20, which we do not have); 2R of Fig. 15.5 with point masses; CTC (15.34)"
notes:
  - "A time-optimal plan uses the full torque range, so it leaves no margin for feedback: computed torque without a limit exceeds it (see the peak torque), and the saturated law cannot correct fully."
  - "Exercise 13.20 is not available; problems/README.md fixes the stand-in: point masses m1 = m2 = 1 kg at the link ends, l1 = l2 = 1 m, |Q1|, |Q2| <= 100 N m, rest-to-rest (0, 0) -> (pi/2, 0)."
  - "theta1 is measured from the x axis, theta2 relative to link 1; gravity acts along -y."
assumptions:
  - "Point masses at the link ends (r_i = l_i, I_i = 0), no joint friction, g = 9.81 m/s^2."
  - "The perturbed plant has m1 = m2 = 1.1 kg; the controller and the plan use 1 kg."
  - "Computed torque uses kP = omega^2, kD = 2 xi omega, omega = 20 rad/s, xi = 1 on both joints."
  - "End-effector errors are [dx, dy] of the tip, x = l1 cos th1 + l2 cos(th1 + th2), y likewise with sin."
robot:
  model: planar_2r
  params: {m1: 1.0, m2: 1.0, l1: 1.0, l2: 1.0}
  torque_limits: [100, 100]
task:
  start: {q: [0, 0], qd: [0, 0]}
  goal: {q: ["90 deg", 0], qd: [0, 0]}
perturbation:
  params: {m1: 1.1, m2: 1.1}
  description: "both masses +10 %"
stages:
  # margin_tradeoff: re-plan with (1 - m) x limits, track each plan with the saturated law (full limits)
  optimal: {cubic: true, baselines: [toppra, ruckig],
            margin_tradeoff: {margins: [0, 0.02, 0.05, 0.1, 0.2], controller: ctc_saturated}}
  replay: {plant: perturbed}
  track:
    controllers:
      - {name: ctc, law: ctc, omega: 20, xi: 1}
      - {name: ctc_saturated, law: ctc, omega: 20, xi: 1, saturate: true}
      - {name: qp, law: qp, omega: 20, xi: 1}
chapter:
  misprints:      # the chapter's misprints this problem meets, checked with its own data
    - {check: eq15_41_critical_xi}
