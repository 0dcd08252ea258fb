"""The CasADi functions the optimal-control modules compile for one robot, kept on the robot.

Building an RK6 phase map folded over its steps, its sensitivity, the mixed-mode dynamics of the
state arcs, or the maximum principle's f, df/dx, df/du and CVODES integrators costs 10 ms to
seconds; a solve calls them hundreds of times and a second refinement of the same robot (a pulse
round, another start) must not rebuild them. They live in one :class:`CompiledFunctions` stored on
the robot instance (:func:`compiled`), so they go away with the robot and nothing has to know a
module-level dictionary by name. A pickled robot (a worker process) arrives with an empty cache.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

ATTRIBUTE = "optimal_functions"  # the robot's attribute holding its CompiledFunctions


@dataclass(eq=False)
class CompiledFunctions:
    """Compiled functions of one robot, each built on first use.

    Attributes
    ----------
    phase_maps : steps -> Phi(x, u, tau), the RK6 phase map (optimal.bangbang)
    phase_sensitivities : steps -> S(x, u, tau) -> (x(tau), dx/dx0, dx/dtau) (optimal.bangbang)
    mixed_dynamics : f(x, p) -> [xdot; Q] of the state-arc modes, or None until built (optimal.arcs)
    mixed_phase_maps : steps -> Phi(x, p, tau) of the mixed modes (optimal.arcs)
    pmp : the maximum principle's f, df/dx, df/du and CVODES integrators (an object of
        optimal.pmp, typed there: importing its class here would make the two modules import
        each other)
    """

    phase_maps: dict[int, ca.Function] = field(default_factory=dict)
    phase_sensitivities: dict[int, ca.Function] = field(default_factory=dict)
    mixed_dynamics: ca.Function | None = None
    mixed_phase_maps: dict[int, ca.Function] = field(default_factory=dict)
    pmp: object | None = None

    def __reduce__(self):
        # compiled functions are rebuilt where they are used, never shipped with a pickled robot
        return (CompiledFunctions, ())


def compiled(robot) -> CompiledFunctions:
    """The robot's :class:`CompiledFunctions`, created empty on first use and stored on the
    instance (its ``optimal_functions`` attribute)."""
    cache = robot.__dict__.get(ATTRIBUTE)
    if not isinstance(cache, CompiledFunctions):
        cache = CompiledFunctions()
        robot.__dict__[ATTRIBUTE] = cache
    return cache
