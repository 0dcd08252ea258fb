title: "Example 396: PD set-point control of a 2R arm, with and without gravity compensation"
source: "Chapter 15, Example 396; PD law (15.93)-(15.96), modified PD (15.97)-(15.99)"
notes:
  - "Plain PD (15.93) settles where G(q) = -kP (q - q_d): a steady error under gravity. The modified PD (15.97) adds D qdd_d + C qd_d + G(q) and settles on q_d."
  - "(15.96) prints - kP (q - q_d); substituting (15.93) into (15.95) gives + kP (q - q_d) (misprint)."
  - "The text gives no numbers; we use Example 394's arm, from (0, 0) to the set point (45 deg, 45 deg) held for 5 s."
assumptions:
  - "m1 = m2 = 1 kg, l1 = l2 = 1 m, r1 = r2 = 0.5 m, I1 = I2 = 1/12 kg m^2, g = 9.81 m/s^2 along -y; kP = 100 N m/rad, kD = 20 N m s/rad on both joints; plant = model."
robot:
  model: planar_2r
  params: {m1: 1, m2: 1, l1: 1, l2: 1, r1: 0.5, r2: 0.5, I1: 0.0833333333333333333, I2: 0.0833333333333333333}
task:
  start: {q: [0, 0], qd: [0, 0]}
  goal: {q: ["45 deg", "45 deg"], qd: [0, 0]}
stages:
  reference:
    kind: setpoints
    setpoints:
      - {q: ["45 deg", "45 deg"], until: 5.0}
  track:
    plant: nominal
    controllers:
      - {name: pd, law: pd, kP: 100, kD: 20}
      - {name: modified_pd, law: modified_pd, kP: 100, kD: 20}
chapter:
  misprints:      # the chapter's misprints this problem meets, checked with its own data
    - {check: eq15_96_kP_sign}
