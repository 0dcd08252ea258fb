title: "UR5: time-optimal pick-and-place swing within the URDF's torque limits, 2 kg payload"
source: "example-robot-data ur5_robot.urdf (Universal Robots UR5); torque limits from its <limit effort>"
notes:
  - "The arm swings from a pick pose to a place pose as fast as its actuators allow; the plan is computed for the empty gripper and replayed and tracked with a 2 kg payload."
assumptions:
  - "Torque limits are the URDF's <limit effort> (150 N m for the shoulder and elbow, 28 N m for the wrist joints); velocity and position limits are not given to the optimal stage, so the optimum is torque-limited only: its joint speeds exceed the URDF's <limit velocity>, which replay and track report."
  - "Rigid links and ideal actuators as in the URDF's inertial data; no joint friction; gravity 9.81 m/s^2 along -z of the base."
  - "Rest to rest; the payload is a point mass at the tool0 frame."
robot:
  model: urdf
  urdf: "example-robot-data:ur_description/urdf/ur5_robot.urdf"
  params: {ee_frame: tool0}
task:
  start: {q: [0, -1.57, 0, -1.57, 0, 0]}
  goal: {q: [1.2, -1.0, 1.0, -1.2, 1.0, 0.8]}
perturbation:
  params: {payload: 2.0}
  description: "2 kg payload in the gripper"
stages:
  # margin_tradeoff: re-plan with (1 - m) x limits, track each plan with the saturated law (full limits)
  # state_limits: false plans with the torque limits only. Within the URDF's velocity limits the
  # 6-7 joint solve is slow (the 120-interval direct OCP with the exact Hessian took over 30 s per
  # solve on 2 cores): issue 10, item 4. Replay and track report the time beyond them.
  optimal: {cubic: true, state_limits: false, margin_tradeoff: {margins: [0, 0.1, 0.2], controller: ctc_saturated}}
  replay: {plant: perturbed}
  track:
    controllers:
      - {name: ctc, law: ctc, omega: 20, xi: 1}
      - {name: ctc_saturated, law: ctc, omega: 20, xi: 1, saturate: true}
      # velocity_limits: false: this plan itself turns the shoulder far beyond the URDF's 3.15 rad/s
      # (the optimal stage does not enforce velocity limits yet), so a QP that keeps them could not
      # follow it; here the torque-limited QP is compared with clipping
      - {name: qp, law: qp, omega: 20, xi: 1, velocity_limits: false}
