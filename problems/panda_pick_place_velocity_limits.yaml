title: "Franka Panda: the pick-and-place swing within the URDF's torque, velocity and position limits, 1 kg payload"
source: "example-robot-data panda.urdf (Franka Emika Panda); torque, velocity and position limits from its <limit effort velocity lower upper> (issue 10)"
notes:
  - "The same swing as panda_pick_place, planned within the URDF's velocity limits (2.175 rad/s joints 1-4, 2.61 rad/s joints 5-7) and joint ranges."
  - "The slowest joint rides its velocity limit and the others are free meanwhile, so the optimum is not unique and no structure is refined: the answer is the 48-interval direct collocation solution within the limits, slowed by the least time scale that holds them between the nodes too, with its grid-error estimate (status warning)."
  - "Finer grids of the same collocation reach shorter plans, and none converges within seconds: benchmarks/fine_grid.py (96 and 192 intervals, in results/benchmarks.md) measures how far; the distance from the optimum stated here is a two-grid estimate, not a bound. config.optimal.fallback_grid: 96 trades seconds for a shorter plan."
assumptions:
  - "Torque, velocity and position limits are the URDF's <limit effort>, <limit velocity> and <limit lower upper>."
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
config:
  optimal: {fallback_grid: 48}   # the finer direct grid: 120 intervals of a 7-joint arm took over 30 s per solve
stages:
  optimal: {cubic: false, baselines: [toppra, ruckig]}
  replay: {plant: perturbed}
  track:
    controllers:
      - {name: ctc, law: ctc, omega: 20, xi: 1}
      - {name: ctc_saturated, law: ctc, omega: 20, xi: 1, saturate: true}
      - {name: qp, law: qp, omega: 20, xi: 1, velocity_limits: false}   # the box QP (its check: BVLS)
