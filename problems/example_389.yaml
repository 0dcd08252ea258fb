title: "Example 389: roots of the characteristic equation l^2 + 6 l + 10 = 0"
source: "Chapter 15, Example 389; (15.26)-(15.27)"
notes:
  - "The text's roots -3 +/- i are reproduced; the free response from x(0) = 1, x'(0) = 0 is shown as well."
assumptions:
  - "Read as m x'' + c x' + k x = 0 with m = 1, c = 6, k = 10."
stages:
  analysis:
    - {kind: second_order, m: 1, c: 6, k: 10, x0: 1, v0: 0, t_eval: 1}
