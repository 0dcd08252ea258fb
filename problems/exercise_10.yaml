title: "Exercise 10: are exactly applied torques enough? (sensing and measurement)"
source: "Chapter 15, Exercise 10 and Section 15.4; evidence from Exercise 6"
notes:
  - "The chapter's text of Exercise 10 ends after its title; we answer the question Section 15.4 raises: if every actuator applies exactly the commanded torque Q_c(t) of (15.101), does the arm follow theta_d(t) without sensing its motion? answer = 'yes' only if the open-loop motion error stays below 1e-6 rad."
  - "Evidence: Exercise 6's time-optimal torques applied unchanged (torque error exactly 0) to the arm with m = 1.01 kg."
assumptions:
  - "Same arm, task and perturbation as Exercise 6 (m l^2 th'' - m g l sin th = Q, m = 1 -> 1.01 kg, l = 1 m, |Q| <= 120 N m, 45 deg -> -45 deg)."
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
  optimal: {cubic: false}
  replay: {plant: perturbed}
  analysis:
    - {kind: torque_question, tolerance: 1.0e-6}
chapter:
  misprints:      # the chapter's misprints this problem meets, checked with its own data
    - {check: eq15_100_damping_sign, args: {c: 0.1}}
