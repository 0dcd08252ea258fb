title: "Example 393: inverted pendulum brought upright, then to a set angle"
source: "Chapter 15, Example 393; model (15.50), laws (15.51) and (15.53), closed loops (15.52) and (15.54)"
notes:
  - "From 30 deg the law (15.51) brings the pendulum upright (theta_d = 0) during 0-3 s; then (15.53) holds the set angle theta_d = 20 deg during 3-6 s. Both are the modified PD law (15.97) with G(q) = -m g l sin q and C = 0."
  - "With plant = model the error obeys m l^2 e'' + kD e' + kP e = 0 exactly (15.52), (15.54): critically damped for kP = 25, kD = 10, m l^2 = 1."
assumptions:
  - "The text gives no numbers; m = 1 kg, l = 1 m, g = 9.81 m/s^2, no friction; kP = 25 N m/rad, kD = 10 N m s/rad."
robot:
  model: inverted_pendulum
  params: {m: 1.0, l: 1.0, c: 0.0, g: 9.81}
task:
  start: {q: ["30 deg"], qd: [0]}
  goal: {q: ["20 deg"], qd: [0]}
stages:
  reference:
    kind: setpoints
    setpoints:
      - {q: [0], until: 3.0}
      - {q: ["20 deg"], until: 6.0}
  track:
    plant: nominal
    controllers:
      - {name: pd_gravity, law: modified_pd, kP: 25, kD: 10}
  analysis:
    - {kind: second_order, label: closed_loop, m: 1, c: 0, k: 0, kP: 25, kD: 10, x0: 0.5235987755982988, v0: 0, t_eval: 3}
