title: "Exercise 3: PID gains by pole placement"
source: "Chapter 15, Exercise 3; plant (15.6), law f = -kP e - kD x' - kI int(e)"
notes:
  - "Differentiating once, the closed loop is the third-order m e''' + (c + kD) e'' + (k + kP) e' + kI e = 0 (the chapter's printed equation has only second-order terms with kI e appended: misprint)."
  - "Matching m (l^2 + 2 xi w l + w^2)(l + beta): kD = m (2 xi w + beta) - c, kP = m (w^2 + 2 xi w beta) - k, kI = m w^2 beta."
assumptions:
  - "m = 1, c = 1, k = 4, xi = 0.7, omega = 10 rad/s, beta = 20 1/s."
stages:
  analysis:
    - {kind: pid_pole_placement, m: 1, c: 1, k: 4, xi: 0.7, omega: 10, beta: 20}
chapter:
  misprints:      # the chapter's misprints this problem meets, checked with its own data
    - {check: ex03_closed_loop}
