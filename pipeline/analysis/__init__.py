"""Pure-numerics linear analysis for the chapter's linear problems (cited as (15.N)).

No file I/O, plotting or printing.  Modules:

second_order    roots, omega_n / xi / damping class (15.15)-(15.25), free response (15.24), (15.30)
steady_state    exercise 2: error equation, steady-state step error (closed form and simulated)
pole_placement  exercise 3: PID gains from (l^2 + 2 xi w l + w^2)(l + beta), generic placement
linearize       CasADi Jacobians (15.79), eigenvalue stability; exercise 4 and Example 395
error_dynamics  computed-torque error matrix (15.36), gains (15.40)-(15.41), Example 392 roots
"""

from .error_dynamics import (
    Example392Roots,
    error_eigenvalues,
    error_matrix,
    example392_roots,
    gains_from_omega_xi,
    oscillator_error_roots,
    oscillator_error_roots_as_printed,
    oscillator_roots_printed_15_49,
)
from .linearize import (
    Linearization,
    Stability,
    eigen_stability,
    linearize,
    pendulum_jacobian_as_printed,
    pendulum_reference,
    pendulum_system,
)
from .pole_placement import (
    PIDDesign,
    pid_closed_loop_poles,
    pid_closed_loop_poly,
    pid_from_xi_omega_beta,
    place_pid,
    printed_exercise3_roots,
)
from .second_order import (
    CRITICAL_RTOL,
    DAMPING_CLASSES,
    FreeResponseCoefficients,
    SecondOrder,
    characteristic_roots,
    complex_form_coefficients,
    damping,
    free_response,
    free_response_coefficients,
    free_response_numeric,
    real_form_coefficients,
    sort_roots,
)
from .steady_state import (
    ErrorEquation,
    StepError,
    error_equation,
    error_equation_rhs,
    printed_error_equation_rhs,
    simulate_step_error,
    steady_state_error_pd,
    steady_state_error_simulated,
    step_steady_state_error,
)

__all__ = [
    # second_order
    "CRITICAL_RTOL", "DAMPING_CLASSES", "FreeResponseCoefficients", "SecondOrder",
    "characteristic_roots", "complex_form_coefficients", "damping", "free_response",
    "free_response_coefficients", "free_response_numeric", "real_form_coefficients",
    "sort_roots",
    # steady_state
    "ErrorEquation", "StepError", "error_equation", "error_equation_rhs",
    "printed_error_equation_rhs", "simulate_step_error", "steady_state_error_pd",
    "steady_state_error_simulated", "step_steady_state_error",
    # pole_placement
    "PIDDesign", "pid_closed_loop_poles", "pid_closed_loop_poly", "pid_from_xi_omega_beta",
    "place_pid", "printed_exercise3_roots",
    # linearize
    "Linearization", "Stability", "eigen_stability", "linearize",
    "pendulum_jacobian_as_printed", "pendulum_reference", "pendulum_system",
    # error_dynamics
    "Example392Roots", "error_eigenvalues", "error_matrix", "example392_roots",
    "gains_from_omega_xi", "oscillator_error_roots", "oscillator_error_roots_as_printed",
    "oscillator_roots_printed_15_49",
]
