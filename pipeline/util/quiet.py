"""CasADi and IPOPT options that keep solver output off the terminal unless it is asked for.

IPOPT's banner and iteration log, CasADi's timing table and its evaluation warnings (the
``refine:nlp_g failed: NaN detected`` flood of a refinement whose line search steps outside
the model's domain) are written from C++ straight to the process's stdout / stderr, where no
Python caller can catch them. What matters reaches the stage's message and the report through
the solver's return status. To see them: set ``PIPELINE_SOLVER_OUTPUT=1`` in the environment,
call :func:`set_solver_output`, or set the level of the logger ``pipeline.solvers`` to DEBUG
(its own level: a root logger at DEBUG does not count), e.g. beside ``--verbose``. Read when a
solver is built.
"""

from __future__ import annotations

import logging
import os
from typing import Any

_ENV = "PIPELINE_SOLVER_OUTPUT"
LOGGER = "pipeline.solvers"
_asked: bool | None = None  # None: the environment decides


def set_solver_output(show: bool | None) -> None:
    """Show solver output (True), hide it (False) or let ``PIPELINE_SOLVER_OUTPUT`` decide (None)."""
    global _asked
    _asked = show


def solver_output() -> bool:
    """Whether solver output was asked for."""
    if _asked is not None:
        return _asked
    level = logging.getLogger(LOGGER).level  # NOTSET (0) unless someone set this logger's level
    return (logging.NOTSET < level <= logging.DEBUG
            or os.environ.get(_ENV, "").strip().lower() in ("1", "true", "yes", "on"))


def nlpsol_options(ipopt: dict[str, Any], **casadi: Any) -> dict[str, Any]:
    """Options of an IPOPT nlpsol: ``ipopt`` (IPOPT's own, e.g. tol, max_iter) and ``casadi``
    (nlpsol's), with the output options added: silent unless asked for."""
    show = solver_output()
    out: dict[str, Any] = {"print_time": show, "show_eval_warnings": show, **casadi}
    out["ipopt"] = {"print_level": 5 if show else 0, "sb": "yes", **ipopt}
    return out


def integrator_options(**casadi: Any) -> dict[str, Any]:
    """Options of a CVODES integrator with its warnings (CasADi's and SUNDIALS') off unless asked for."""
    show = solver_output()
    return {"show_eval_warnings": show, "disable_internal_warnings": not show, **casadi}
