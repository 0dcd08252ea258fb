title: "UR5: the time-optimal swing replayed and tracked in MuJoCo, a second, independent engine"
source: "example-robot-data ur5_robot.urdf (Universal Robots UR5); the task of ur5_pick_place; MuJoCo (mujoco on PyPI) as the plant (issue 32)"
notes:
  - "The plan is ur5_pick_place's (torque limits only, the empty gripper). Its torques are replayed open loop on MuJoCo's model of the nominal arm, which must reach the plan's goal within what MuJoCo's integrator explains; computed torque then tracks it on MuJoCo's model of the arm with the 2 kg payload."
assumptions:
  - "Torque limits are the URDF's <limit effort>; velocity and position limits are not given to the optimal stage (state_limits: false)."
  - "MuJoCo's model is written from the plant's Pinocchio model (joint placements, axes, inertias; no geometry, no contacts, no joint ranges), so its dynamics are (15.33) and nothing else; RK4 with steps of at most 1e-4 s landing on every switch instant."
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
  optimal: {cubic: false, state_limits: false}
  replay: {plant: nominal, engine: mujoco, mujoco: {max_step: 1.0e-4, integrator: RK4}}
  track:
    engine: mujoco
    controllers:
      - {name: ctc, law: ctc, omega: 20, xi: 1}
