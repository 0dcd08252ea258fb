title: "Franka Panda: the pick-and-place swing within the URDF's torque, velocity and position limits, 1 kg payload"
source: "example-robot-data panda.urdf (Franka Emika Panda); torque, velocity and position limits from its <limit effort velocity lower upper> (issue 10)"
notes:
  - "The same swing as panda_pick_place, planned within the URDF's velocity limits (2.175 rad/s joints 1-4, 2.61 rad/s joints 5-7) and joint ranges."
  - "The slowest joint rides its velocity limit and the others are free meanwhile, so the optimum is not unique and no structure is refined: the collocation solution is refined on its own mesh (optimal.mesh: intervals added where the defect or a junction says, until T settles, at most 10 meshes, each regularised by 1e-2 of the squared torques and the last re-solved without it), the free joints picked by the least squared torque at T (1 + 1e-6), re-timed within every limit between the nodes too; the certificate (KKT of the final mesh, mesh gap, the mesh resolving the motion the plan follows, limits, goal, re-timing) is not verified yet (status warning)."
  - "benchmarks/fine_grid.py measures uniform 96- and 192-interval grids of the same collocation (results/benchmarks.md), the references the mesh answer is compared with in docs/solvers.md."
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
  optimal: {fallback_grid: 48}   # the equal intervals the arcs are read on (the mesh refines the collocation itself)
stages:
  optimal: {cubic: false, baselines: [toppra, ruckig]}
  replay: {plant: perturbed}
  track:
    controllers:
      - {name: ctc, law: ctc, omega: 20, xi: 1}
      - {name: ctc_saturated, law: ctc, omega: 20, xi: 1, saturate: true}
      - {name: qp, law: qp, omega: 20, xi: 1, velocity_limits: false}   # the box QP (its check: BVLS)
