title: "Exercise 4: linearisation and stability at the origin"
source: "Chapter 15, Exercise 4; linearisation (15.79)"
notes:
  - "x1' = x2^2 + x1 cos x2, x2' = x2 + (1 + x1 + x2) x1 + x1 sin x2, linearised at the origin (an equilibrium) by CasADi automatic differentiation."
assumptions:
  - "The operating point is the origin, x = (0, 0); there is no input."
stages:
  analysis:
    - kind: linearize
      system: ode
      ode:
        states: [x1, x2]
        inputs: []
        rhs: ["x2^2 + x1*cos(x2)", "x2 + (1 + x1 + x2)*x1 + x1*sin(x2)"]
      x0: [0, 0]
