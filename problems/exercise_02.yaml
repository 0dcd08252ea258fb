title: "Exercise 2: steady-state error of a modified PD law under a step"
source: "Chapter 15, Exercise 2; plant (15.6), law f = -kP e - kD x'"
notes:
  - "With f = -kP e - kD x' and e = x - xd (xd constant), the error obeys m e'' + (c + kD) e' + (k + kP) e = -k xd; the chapter prints the right-hand side as +k xd (misprint)."
  - "e_ss is the closed form -k xd / (k + kP); e_ss_simulated is e(30 s) from rest at x = 0 (DOP853, rtol 1e-12)."
assumptions:
  - "m = 1, c = 1, k = 4, kP = 12, kD = 4, unit step xd = 1."
stages:
  analysis:
    - {kind: steady_state, m: 1, c: 1, k: 4, kP: 12, kD: 4, xd: 1, t_sim: 30}
chapter:
  misprints:      # the chapter's misprints this problem meets, checked with its own data
    - {check: ex02_rhs_sign}
