title: "Example 392: computed force control of an oscillator"
source: "Chapter 15, Example 392; law (15.44), error equation (15.46), roots (15.47)-(15.49)"
notes:
  - "With an exact model the error obeys e'' + kD e' + kP e = 0 (15.46), whose roots are (-kD +/- sqrt(kD^2 - 4 kP)) / 2; (15.48) prints them without the 1/2, and (15.49) writes m l^2 where (15.46) is monic."
  - "The text gives no numbers; we take m = 1, c = 0.5, k = 4, kP = 100, kD = 10 (xi = 0.5, omega = 10) and start the mass 0.1 m off the cubic reference x: 0 -> 1 m in 2 s, so the error decay is visible."
assumptions:
  - "Plant = model (the example's premise); initial error e(0) = 0.1 m, e'(0) = 0."
robot:
  model: mass_spring_damper
  params: {m: 1.0, c: 0.5, k: 4.0}
task:
  start: {q: [0.0], qd: [0.0]}
  goal: {q: [1.0], qd: [0.0]}
stages:
  reference: {kind: cubic, duration: 2.0}
  track:
    plant: nominal
    initial_error: [0.1]
    controllers:
      - {name: cfc, law: ctc, kP: 100, kD: 10}
  analysis:
    - {kind: error_dynamics, kP: [100], kD: [10]}
chapter:
  misprints:      # the chapter's misprints this problem meets, checked with its own data
    - {check: eq15_48_roots}
    - {check: eq15_49_monic, args: {m_probe: 2.0}}
