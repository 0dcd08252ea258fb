"""Control laws of the chapter (feedback parts as CasADi expressions, and the scipy callback)."""

from pipeline.control.laws import TrackingController, gains_for, law_sx

__all__ = ["TrackingController", "gains_for", "law_sx"]
