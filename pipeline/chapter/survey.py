"""Example 391's survey of robot control methods, as data (shown in the index and its report)."""

# Example 391 surveys control methods; it becomes this table, not a computation.
METHODS = [
    ("Computed torque (feedback linearisation)", "cancel the nonlinear dynamics with the model, impose linear error "
     "dynamics (15.34)-(15.38)", "full nominal model D, H, G", "exact tracking with an exact model; no robustness to "
     "model error by itself"),
    ("Linear (P, PI, PD, PID)", "linearise about an operating point, design a linear controller (15.71)-(15.79)",
     "a local linear model", "stability only near the operating point"),
    ("Adaptive", "estimate uncertain or slowly varying parameters online", "model structure, not values",
     "convergence under persistent excitation; suits low-DOF robots"),
    ("Robust", "design for the nominal model plus bounded uncertainty (e.g. payload range)", "nominal model and "
     "uncertainty bounds", "performance over the whole uncertainty set"),
    ("Gain scheduling", "linear controllers at several operating points, interpolated between them",
     "local linear models along the range", "local, between scheduling points"),
]
