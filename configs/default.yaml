# Numerical settings shared by every problem; a problem file may override any key under `config:`.
optimal:
  grid: 30              # intervals of the direct (multiple-shooting) transcription: finds the structure
  multistart: 8         # initial guesses tried (torque sign patterns per joint); best refined optimum kept
  rk_steps: 4           # RK4 substeps per direct interval
  ipopt_tol: 1.0e-9
  max_iter: 1000
  refine: true          # multi-phase shooting on the switching times after the direct solve
  refine_steps: 400     # RK6 steps over all bang-bang phases of the refinement (shared by length)
  refine_tol: 1.0e-13
  saturation_tol: 1.0e-3
  max_transition: 2
  verify_rtol: 1.0e-12
  pmp_check: true       # costates integrated backwards: switching functions, Hamiltonian, missed pulses
  baseline_gridpoints: 200
simulate:
  method: DOP853
  rtol: 1.0e-11
  atol: 1.0e-12
  samples: 400
report:
  figures: true
  html: true
