title: "UR5: the pick-and-place swing within the URDF's torque and velocity limits, 2 kg payload"
source: "example-robot-data ur5_robot.urdf (Universal Robots UR5); torque and velocity limits from its <limit effort velocity> (issue 10)"
notes:
  - "The same swing as ur5_pick_place, planned within the URDF's velocity limits (3.15 rad/s shoulder and elbow, 3.2 rad/s wrist): the torque-only optimum turns the shoulder at 26 rad/s."
  - "The shoulder rides its velocity limit; the other joints are free while it cruises, so the optimum is not unique and no structure is refined: the collocation solution is refined on its own mesh (optimal.mesh: intervals added where the defect or a junction says, until T settles, at most 10 meshes, each regularised by 1e-2 of the squared torques and the last re-solved without it), the free joints picked by the least squared torque at T (1 + 1e-6), re-timed within every limit between the nodes too; the certificate (KKT of the final mesh, mesh gap, the mesh resolving the motion the plan follows, limits, goal, re-timing) is not verified yet (status warning)."
  - "benchmarks/fine_grid.py measures uniform 96- and 192-interval grids of the same collocation (results/benchmarks.md), the references the mesh answer is compared with in docs/solvers.md."
assumptions:
  - "Torque and velocity limits are the URDF's <limit effort> and <limit velocity>; position limits its <limit lower upper>."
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
