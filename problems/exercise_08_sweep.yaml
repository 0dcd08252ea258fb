title: "Exercise 8 swept: how robust is computed torque to the 2R's masses and its gains?"
source: "Chapter 15, Exercise 8 (the plan and plant of problems/exercise_08.yaml); a Monte Carlo sweep over the masses and the CTC bandwidth"
notes:
  - "The plan, the nominal model and the perturbed plant of `pipeline run` are those of exercise_08.yaml (the torque-margin trade-off and the QP law left out: this file is about the sweep)."
  - "`pipeline sweep exercise_08_sweep` draws 1000 plants (m1 uniform in [0.9, 1.1] kg, m2 normal with mean 1 kg and sigma 0.05 kg) and tracks each with computed torque (omega = 20 rad/s) and with its saturated form at three bandwidths."
assumptions:
  - "Point masses at the link ends (r_i = l_i, I_i = 0), no joint friction, g = 9.81 m/s^2; the controller and the plan use 1 kg."
  - "Computed torque uses kP = omega^2, kD = 2 xi omega, xi = 1 on both joints; the sweep's grid sets omega of `ctc_saturated` to 10, 20 and 40 rad/s."
  - "A sample succeeds when |q(T) - q_d(T)| <= 0.05 rad on every joint for both controllers. The unsaturated law's peak torque is reported, not judged: on a time-optimal plan it always exceeds the limits (exercise_08)."
robot:
  model: planar_2r
  params: {m1: 1.0, m2: 1.0, l1: 1.0, l2: 1.0}
  torque_limits: [100, 100]
task:
  start: {q: [0, 0], qd: [0, 0]}
  goal: {q: ["90 deg", 0], qd: [0, 0]}
perturbation:
  params: {m1: 1.1, m2: 1.1}
  description: "both masses +10 % (the single run; the sweep draws its own plants)"
stages:
  optimal: {cubic: true}
  replay: {plant: perturbed}
  track:
    controllers:
      - {name: ctc, law: ctc, omega: 20, xi: 1}
      - {name: ctc_saturated, law: ctc, omega: 20, xi: 1, saturate: true}
sweep:
  samples: 1000
  seed: 1
  params: {m1: {uniform: [0.9, 1.1]}, m2: {normal: [1.0, 0.05]}}
  gains: {ctc_saturated: {omega: [10, 20, 40]}}
  success: {final_error_q: 0.05}
