# reproduces sweep sample 584 (grid point 2): pipeline run worst_2.yaml
# (stacks of 32 samples as one CVODES problem (sweep.stack), each sample's error control that of a run of its own: `pipeline run` reproduces its values to the integration tolerances; sweep.stack: 1 makes them equal to the bit)
title: 'Exercise 8 swept: how robust is computed torque to the 2R''s masses and its
  gains?'
source: Chapter 15, Exercise 8 (the plan and plant of problems/exercise_08.yaml);
  a Monte Carlo sweep over the masses and the CTC bandwidth
notes:
- 'The plan, the nominal model and the perturbed plant of `pipeline run` are those
  of exercise_08.yaml (the torque-margin trade-off and the QP law left out: this file
  is about the sweep).'
- '`pipeline sweep exercise_08_sweep` draws 1000 plants (m1 uniform in [0.9, 1.1]
  kg, m2 normal with mean 1 kg and sigma 0.05 kg) and tracks each with computed torque
  (omega = 20 rad/s) and with its saturated form at three bandwidths.'
assumptions:
- Point masses at the link ends (r_i = l_i, I_i = 0), no joint friction, g = 9.81
  m/s^2; the controller and the plan use 1 kg.
- Computed torque uses kP = omega^2, kD = 2 xi omega, xi = 1 on both joints; the sweep's
  grid sets omega of `ctc_saturated` to 10, 20 and 40 rad/s.
- 'A sample succeeds when |q(T) - q_d(T)| <= 0.05 rad on every joint for both controllers.
  The unsaturated law''s peak torque is reported, not judged: on a time-optimal plan
  it always exceeds the limits (exercise_08).'
robot:
  model: planar_2r
  params:
    m1: 1.0
    m2: 1.0
    l1: 1.0
    l2: 1.0
  torque_limits:
  - 100.0
  - 100.0
  locked_joints: {}
task:
  start:
    q:
    - 0.0
    - 0.0
    qd:
    - 0.0
    - 0.0
  goal:
    q:
    - 1.5707963267948966
    - 0.0
    qd:
    - 0.0
    - 0.0
perturbation:
  params:
    m1: 1.0263642567708184
    m2: 1.1396353532206174
  description: sweep sample 584 (seed 1)
stages:
  optimal:
    cubic: true
    baselines: []
    torque_margin: 0.0
    state_limits: true
  replay:
    plant: perturbed
    engine: default
    settle: 0.5
    settle_band: 0.001
  track:
    plant: perturbed
    engine: default
    settle: 0.5
    settle_band: 0.001
    controllers:
    - name: ctc
      law: ctc
      omega: 20.0
      xi: 1.0
      saturate: false
      delay: 0
      velocity_limits: true
    - name: ctc_saturated
      law: ctc
      omega: 40.0
      xi: 1.0
      saturate: true
      delay: 0
      velocity_limits: true
chapter:
  misprints: []
config: {}
