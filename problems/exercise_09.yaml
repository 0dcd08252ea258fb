title: "Exercise 9: PR planar arm, time-optimal force and torque, gravity +10 %, computed-torque correction"
source: "Chapter 15, Exercise 9 (stands in for Exercise 14.13, which we do not have); PR arm; CTC (15.34)"
notes:
  - "A time-optimal plan uses the full torque range, so it leaves no margin for feedback: computed torque without a limit exceeds it (see the peak torque), and the saturated law cannot correct fully."
  - "Exercise 14.13 is not available; problems/README.md fixes the stand-in: a prismatic joint d along the horizontal x axis carrying m1, a revolute joint on the slider with theta2 from the x axis, a point mass m2 at l2; m1 = m2 = 1 kg, l2 = 1 m, |F1| <= 100 N, |Q2| <= 100 N m, rest-to-rest (d, theta2): (0, 0) -> (1 m, pi/2)."
  - "Gravity acts along -y, so it loads only the revolute joint."
assumptions:
  - "Point masses, no friction, nominal g = 9.81 m/s^2."
  - "The perturbed plant has g = 10.791 m/s^2 (+10 %); the controller and the plan use 9.81."
  - "Computed torque uses kP = omega^2, kD = 2 xi omega, omega = 20 rad/s, xi = 1 on both joints."
  - "End-effector errors are [dx, dy] of the tip, x = d + l2 cos th2, y = l2 sin th2."
robot:
  model: planar_pr
  params: {m1: 1.0, m2: 1.0, l2: 1.0}
  torque_limits: [100, 100]
task:
  start: {q: [0, 0], qd: [0, 0]}
  goal: {q: [1.0, "90 deg"], qd: [0, 0]}
perturbation:
  params: {g: 10.791}
  description: "gravity +10 %"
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
