title: "Example 390: complex roots and the real form of the response"
source: "Chapter 15, Example 390; (15.28)-(15.32)"
notes:
  - "C1, C2 (complex conjugates) come from the initial conditions; A = C1 + C2 and B = (C1 - C2) i of (15.31)-(15.32) are real, and e^(at)(A cos bt + B sin bt) equals the complex form."
assumptions:
  - "The system of Example 389 (roots -3 +/- i) from x(0) = 1, x'(0) = 0."
stages:
  analysis:
    - {kind: real_form, m: 1, c: 6, k: 10, x0: 1, v0: 0, t_end: 3}
