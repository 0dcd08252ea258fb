"""Control laws of the chapter as controller callbacks for pipeline.simulate."""

from pipeline.control.laws import make_controller, gains_for, error_matrix

__all__ = ["make_controller", "gains_for", "error_matrix"]
