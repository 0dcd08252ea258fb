# Numerical settings shared by every problem; a problem file may override any key under `config:`.
optimal:
  grid: 24              # intervals of the direct (multiple-shooting) transcription: finds the structure
  multistart: 3         # initial guesses tried (torque sign patterns per joint, most different first: all
                        # bang-bang, all holding, then mixtures); best refined optimum kept. 3 finds the
                        # same optimum as 8 on exercises 8, 9, the 3R and the 6R arm (benchmarks/)
  rk_steps: 1           # RK4 substeps per direct interval (the grid only has to reveal the structure)
  transcription: auto   # direct OCP: shooting (RK4 on the forward dynamics), collocation (inverse dynamics, no
                        # mass-matrix inverse: ~7x faster for 6-7 joints), auto = collocation from 4 joints on
  hessian: limited-memory  # IPOPT Hessian of the direct NLP: L-BFGS builds 20x faster than exact here
  ipopt_tol: 1.0e-6     # the direct solution only has to reveal the structure
  max_iter: 300         # a guess that has not converged by then is dropped from the multi-start
  max_wall_time: 600.0  # s per solve (direct or refinement): a hang guard only. Every answer is bounded by
                        # iteration counts (max_iter, SLSQP's caps, pulse_rounds), so it is the same on any
                        # machine; a solve that runs past this stops the stage with "out of wall time", never
                        # with a coarser grid's answer or another start's
  refine: true          # multi-phase shooting on the switching times after the direct solve
  refine_margin: 0.005  # ... of every distinct structure whose direct T is within 0.5 % of the best (the
                        # grid over-estimates each structure by ~0.2 %: a structure 0.5 % slower is not refined)
  refine_steps: 64      # RK6 steps per bang-bang phase of the refinement (error ~ (tau/64)^6) ...
  refine_max_step: 2.5e-3  # ... doubled until the step is below this (s): long phases of unstable plants
  goal_tol: 1.0e-6      # the plan must reach the goal within this (relative to the state scale)
  refine_tol: 1.0e-13
  saturation_tol: 2.0e-2  # |u|/limit above 1 - tol is a bang: IPOPT's barrier keeps a bang ~mu N/|phi| inside its
                         # bound, so on fine grids (N = 800: 0.998) a tight tolerance would see interior arcs
  max_transition: 2      # a longer interior run is a singular / unconstrained arc: not bang-bang
  fallback_grid: 120     # then the direct OCP is re-solved on this grid instead of forcing a structure
  verify_rtol: 1.0e-12
  pmp_check: true       # costates integrated backwards: switching functions, Hamiltonian, missed pulses
  pmp_grid: 1000        # ... tested on this many instants: resolution T/1000, the width of an inserted pulse
  pulse_rounds: 3       # a pulse the switching functions ask for is inserted and the switches refined again,
                        # up to this many rounds while T decreases (a 7-joint wrist needs more than one);
                        # each round at most 5 x its refinement's iterations (at least 100)
  baseline_gridpoints: 200
  workers: auto          # processes sharing the multi-start solves (forked; 'auto' = usable cores, 1 = serial)
simulate:
  backend: casadi       # casadi: plant + plan + law as one CVODES ODE; scipy: DOP853 with Python callbacks
  method: DOP853        # scipy backend's integrator
  rtol: 1.0e-12         # both restart at every break of the plan (switch instants)
  atol: 1.0e-13
  samples: 400
  max_wall_time: 300.0  # s per simulation: one that runs longer stops with an error, never hangs
  sampled: fixed        # digital controllers: fixed DOP853 steps <= 1 ms per held-torque interval (adaptive: solve_ivp)
report:
  figures: true
  html: true
  plan_rate: 1000       # Hz: plan.csv rows for a robot or simulator (each switch instant added, both sides)
