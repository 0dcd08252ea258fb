title: "Exercise 4: linearisation and stability at the origin"
source: "Chapter 15, Exercise 4; linearisation (15.79)"
notes:
  - "x1' = x2^2 + x1 cos x2, x2' = x2 + (1 + x1 + x2) x1 + x1 sin x2, linearised at the origin (an equilibrium) by CasADi automatic differentiation."
assumptions:
  - "The operating point is the origin, x = (0, 0); there is no input."
stages:
  analysis:
    - {kind: linearize, system: exercise_04, x0: [0, 0]}
