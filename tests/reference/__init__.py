"""Independent reference solutions for the chapter-15 exercises.

Every module in this package re-derives its model from first principles (Lagrange's
equations written out by hand) and solves it with numpy + scipy only.  Nothing here
imports from ``pipeline`` or uses CasADi, so these values can be used by pytest to
check the pipeline's answers.

Modules
-------
one_link     exercise 6 (one-link inverted arm, time-optimal + open-loop + CTC + cubic)
mass_spring  exercise 7 (mass-spring, closed-form phase-plane solution)
planar_2r    exercise 8 (2R point-mass arm, shooting on switching times + PMP check)
planar_pr    exercise 9 (PR point-mass arm, same machinery)
"""
