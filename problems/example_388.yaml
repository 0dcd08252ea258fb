title: "Example 388: stability of a controlled oscillator, damping ratio and natural frequency"
source: "Chapter 15, Example 388; closed loop (15.13), characteristic equation (15.15), roots (15.16)-(15.19), omega_n and xi (15.22)-(15.23)"
notes:
  - "The text gives no numbers; we take m = 1, c = 1, k = 4 and compare the open loop with three gain pairs, one per damping class."
assumptions:
  - "open: kP = kD = 0; under: kP = 12, kD = 4; critical: kP = 12, kD = 7; over: kP = 12, kD = 20 (SI units)."
stages:
  analysis:
    - {kind: second_order, label: open, m: 1, c: 1, k: 4, x0: 1, v0: 0, t_eval: 1}
    - {kind: second_order, label: under, m: 1, c: 1, k: 4, kP: 12, kD: 4, x0: 1, v0: 0, t_eval: 1}
    - {kind: second_order, label: critical, m: 1, c: 1, k: 4, kP: 12, kD: 7, x0: 1, v0: 0, t_eval: 1}
    - {kind: second_order, label: over, m: 1, c: 1, k: 4, kP: 12, kD: 20, x0: 1, v0: 0, t_eval: 1}
