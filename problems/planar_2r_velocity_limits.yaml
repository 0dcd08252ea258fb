title: "2R planar arm of exercise 8 within velocity limits: arcs on the limits, junction times exact"
source: "Chapter 15, Exercise 8 arm and task (problems/README.md stand-in), with |qd_i| <= 8 rad/s added (issue 10)"
notes:
  - "Without velocity limits the time-optimal elbow reaches ~25 rad/s; at 8 rad/s both joints ride their limit on arcs where the torque follows from the dynamics (qdd = 0)."
  - "The junction times are refined on the phase durations and checked by the multi-phase KKT conditions and the gap to a 120-interval direct solution."
assumptions:
  - "Point masses at the link ends (r_i = l_i, I_i = 0), no joint friction, g = 9.81 m/s^2 (as exercise 8)."
  - "Velocity limits 8 rad/s on both joints, imposed on the whole motion."
robot:
  model: planar_2r
  params: {m1: 1.0, m2: 1.0, l1: 1.0, l2: 1.0}
  torque_limits: [100, 100]
  velocity_limits: [8, 8]
task:
  start: {q: [0, 0], qd: [0, 0]}
  goal: {q: ["90 deg", 0], qd: [0, 0]}
stages:
  optimal: {cubic: false, baselines: [toppra, ruckig]}
