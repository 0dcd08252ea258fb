title: "Exercise 1: free response of three second-order systems"
source: "Chapter 15, Exercise 1; characteristic equation (15.15), roots (15.16), omega_n and xi (15.22)-(15.23), damping classes after (15.23)"
notes:
  - "x(1) is the free response at t = 1 s from x(0) = 1, x'(0) = 0, in closed form (cross-checked by DOP853 at rtol 1e-12)."
assumptions:
  - "Each system is x'' + c x' + k x = 0 with unit mass; (a) c=2, k=5; (b) c=2, k=1; (c) c=4, k=1."
stages:
  analysis:
    - {kind: second_order, label: a, m: 1, c: 2, k: 5, x0: 1, v0: 0, t_eval: 1}
    - {kind: second_order, label: b, m: 1, c: 2, k: 1, x0: 1, v0: 0, t_eval: 1}
    - {kind: second_order, label: c, m: 1, c: 4, k: 1, x0: 1, v0: 0, t_eval: 1}
