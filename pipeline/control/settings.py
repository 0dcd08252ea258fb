"""Small frozen records that say how a law runs: its gains, its torque limits, its sampling.

They replace the loose keyword arguments (``gains=(kP, kD, kI)``, ``limits=``, ``saturate=``,
``digital={...}``) that used to travel from the track stage down to the integrators.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Gains:
    """kP, kD, kI of a law, each (n,) or None (a law that does not use it)."""

    kP: np.ndarray | None = None
    kD: np.ndarray | None = None
    kI: np.ndarray | None = None


@dataclass(frozen=True)
class Sampling:
    """A digital controller: the law is evaluated at ``rate`` Hz and held (zero-order hold).

    Attributes
    ----------
    rate : float       Hz
    delay : int        whole samples between measurement and output, >= 0
    noise_std : float  std of the Gaussian noise on the measured q (rad) and qd (rad/s)
    seed : int         seed of that noise
    """

    rate: float
    delay: int = 0
    noise_std: float = 0.0
    seed: int = 0

    @classmethod
    def of(cls, spec) -> Sampling | None:
        """The sampling of a controller spec (pipeline.spec.schema.ControllerSpec), or None when continuous."""
        if spec.rate is None:
            return None
        noise = spec.noise
        return cls(float(spec.rate), int(spec.delay), noise.std if noise else 0.0, noise.seed if noise else 0)

    def as_dict(self) -> dict:
        """The record as summary.json shows it (``sampling`` of a controller)."""
        return {"rate": self.rate, "delay": self.delay, "noise_std": self.noise_std, "seed": self.seed}


@dataclass(frozen=True, eq=False)
class Law:
    """A control law with everything it needs besides the plan and the plant.

    Attributes
    ----------
    kind : str        'open_loop' or a law of pipeline.control.laws ('ctc', 'pd', ..., 'qp')
    gains : Gains
    limits : (n,) or None      torque limits (N m, N): the clip of ``saturate``, the box of law qp
    saturate : bool            clip the torque to ``limits`` (actuator saturation)
    sampling : Sampling or None   digital control; None: continuous
    velocity_limits : (n,) or None   law qp's velocity rows (rad/s, m/s); None: no rows
    velocity_horizon : float or None s, the rows' horizon; None: the sample period, else 5 ms
    """

    kind: str = "open_loop"
    gains: Gains = Gains()
    limits: np.ndarray | None = None
    saturate: bool = False
    sampling: Sampling | None = None
    velocity_limits: np.ndarray | None = None
    velocity_horizon: float | None = None

    @property
    def horizon(self) -> float:
        """s: the velocity rows' horizon as law qp uses it."""
        if self.velocity_horizon:
            return float(self.velocity_horizon)
        return 1.0 / self.sampling.rate if self.sampling is not None else 0.005
