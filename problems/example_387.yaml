title: "Example 387: mass-spring-damper under open-loop and closed-loop control"
source: "Chapter 15, Example 387; model (15.6), open-loop force (15.7), feedback laws (15.8) and (15.9), closed loop (15.10)"
notes:
  - "The text gives no numbers; we choose m = 1 kg, c = 1 N s/m, k = 4 N/m and a cubic rest-to-rest move x: 0 -> 1 m in 2 s, on a plant whose mass is 20 % larger than modelled."
  - "(15.8) prints f = f_c + kD e' + kP e; with e = x - xd that is positive feedback (it pushes further when the mass lags). The law used here, ff_pd, is f = f_c - kD e' - kP e."
  - "The pure feedback law (15.9) tracks with a lag and a steady error (15.10): it has no feedforward."
assumptions:
  - "Gains kP = 100 N/m, kD = 20 N s/m for both feedback laws."
  - "Perturbed plant: m = 1.2 kg (unmodelled payload); the open-loop force and the controllers use m = 1 kg."
robot:
  model: mass_spring_damper
  params: {m: 1.0, c: 1.0, k: 4.0}
task:
  start: {q: [0.0], qd: [0.0]}
  goal: {q: [1.0], qd: [0.0]}
perturbation:
  params: {m: 1.2}
  description: "mass +20 %"
stages:
  reference: {kind: cubic, duration: 2.0}
  replay: {plant: perturbed}
  track:
    controllers:
      - {name: ff_pd, law: ff_pd, kP: 100, kD: 20}
      - {name: pd, law: pd, kP: 100, kD: 20}
  analysis:
    - {kind: second_order, label: closed_loop, m: 1.0, c: 1.0, k: 4.0, kP: 100, kD: 20, x0: 1, v0: 0, t_eval: 1}
chapter:
  misprints:      # the chapter's misprints this problem meets, checked with its own data
    - {check: eq15_8_feedback_sign}
