title: "Franka Panda: time-optimal pick-and-place swing within the URDF's torque limits, 1 kg payload"
source: "example-robot-data panda.urdf (Franka Emika Panda); torque limits from its <limit effort>"
notes:
  - "The arm swings from a pick pose to a place pose as fast as its seven actuators allow; the plan is computed for the empty hand and replayed and tracked with a 1 kg payload."
assumptions:
  - "Torque limits are the URDF's <limit effort> (87 N m for joints 1-4, 12 N m for joints 5-7)."
  - "Velocity and position limits are not given to the optimal stage: the optimum is torque-limited only (its joint speeds exceed the URDF's <limit velocity>, which replay and track report)."
  - "The two finger joints are locked at 0.02 m (a reduced Pinocchio model); rigid links and ideal actuators as in the URDF's inertial data; no joint friction; gravity 9.81 m/s^2 along -z of the base."
  - "Rest to rest; the payload is a point mass at the hand frame panda_hand."
robot:
  model: urdf
  urdf: "example-robot-data:panda_description/urdf/panda.urdf"
  locked_joints: {panda_finger_joint1: 0.02, panda_finger_joint2: 0.02}
  params: {ee_frame: panda_hand}
task:
  start: {q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}
  goal: {q: [1.2, -0.3, 0.5, -1.6, 0.8, 2.2, 2.2]}
perturbation:
  params: {payload: 1.0}
  description: "1 kg payload in the hand"
stages:
  # margin_tradeoff: re-plan with (1 - m) x limits, track each plan with the saturated law (full limits)
  # state_limits: false plans with the torque limits only. Within the URDF's velocity limits the
  # 6-7 joint solve is slow (the 120-interval direct OCP with the exact Hessian took over 30 s per
  # solve on 2 cores): issue 10, item 4. Replay and track report the time beyond them.
  optimal: {cubic: true, state_limits: false, margin_tradeoff: {margins: [0, 0.1], controller: ctc_saturated}}
  replay: {plant: perturbed}
  track:
    controllers:
      - {name: ctc, law: ctc, omega: 20, xi: 1}
      - {name: ctc_saturated, law: ctc, omega: 20, xi: 1, saturate: true}
      # velocity_limits: false: this plan itself exceeds the URDF's <limit velocity> (the optimal
      # stage does not enforce velocity limits yet), so a QP that keeps them could not follow it;
      # here the torque-limited QP is compared with clipping
      - {name: qp, law: qp, omega: 20, xi: 1, velocity_limits: false}
