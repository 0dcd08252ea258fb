"""Sentences of the report that depend on the run: each is built from the run's own settings
(the problem's stages and limits) and results (which stages ran, what their summaries say), so
a report never states what a different run did.
"""

from __future__ import annotations

from typing import Any, Mapping

from pipeline.sim.verdict import VerdictKind


def limit_kinds(torque: bool, velocity: bool, position: bool) -> str:
    """'torque, velocity and position limits', 'velocity limits', ... (those that are on)."""
    kinds = [k for k, on in (("torque", torque), ("velocity", velocity), ("position", position)) if on]
    if not kinds:
        return "no limits"
    return (", ".join(kinds[:-1]) + " and " if len(kinds) > 1 else "") + kinds[-1] + " limits"


def state_limits_in_the_optimum(result: Any) -> str | None:
    """How the plan treats the velocity / position limits, and who reports on them; None when
    the problem has neither.

    Read from the run: whether the optimal stage ran, failed, or planned within the state limits
    (its summary's ``state_limits``), or whether the plan is a given reference; then which of
    replay and track ran (they report the time each run spends beyond the limits).

    Parameters
    ----------
    result : pipeline.runner.Result (its ``problem`` and ``stages``)
    """
    p = result.problem
    vel, pos = p.velocity_limits is not None, p.position_limits is not None
    if not (vel or pos):
        return None
    opt = result.stages.get("optimal")
    if opt is not None and opt.ok:
        head = (f"enforced: the optimal stage plans within the {limit_kinds(True, vel, pos)}"
                if opt.summary.get("state_limits") else
                "not enforced: the optimal stage plans within the torque limits only")
    elif opt is not None:
        head = "not planned: the optimal stage failed"
    elif "reference" in result.stages:
        head = "not planned: the reference motion is given (stages.reference)"
    else:
        head = "not planned: no plan stage ran"
    return head + _reporters(result.stages)


def _reporters(stages: Mapping[str, Any]) -> str:
    """'; replay and track report the time each run spends beyond them' for those that ran."""
    ran = [s for s in ("replay", "track") if stages.get(s) is not None and stages[s].ok]
    if not ran:
        return ""
    if ran == ["replay"]:
        return "; replay reports the time the open loop spends beyond them"
    return f"; {' and '.join(ran)} report{'s' if len(ran) == 1 else ''} the time each run spends beyond them"


def verdict_kind(summary: Mapping[str, Any]) -> VerdictKind:
    """The kind of the optimal stage's verdict, from its summary: a direct-grid answer (nothing
    refined), a refined one whose conditions were not evaluated, verified, or not verified."""
    cert = summary.get("certificate") or {}
    if cert.get("verified"):
        return VerdictKind.VERIFIED
    if summary.get("refined") is None:
        return VerdictKind.DIRECT
    if not summary.get("state_limits") and summary.get("pmp") is None:
        return VerdictKind.NOT_CHECKED
    return VerdictKind.NOT_VERIFIED


def certificate_line(summary: Mapping[str, Any]) -> str:
    """The report's 'certificate of optimality' cell: 'verified: <method>', 'NOT verified:
    <method>', or for an answer whose conditions were never evaluated the method alone (it says
    so: 'none: ...', 'not checked ...'), never 'NOT verified' for a check that did not run."""
    kind = verdict_kind(summary)
    method = str((summary.get("certificate") or {}).get("method", ""))
    if kind is VerdictKind.VERIFIED:
        return f"verified: {method}"
    if kind is VerdictKind.NOT_VERIFIED:
        return f"NOT verified: {method}"
    return method


def figure_caption(name: str, result: Any, caption: str) -> str:
    """The caption of figure ``name`` as the stages that ran support it (``caption``, the
    figure module's own, for the figures whose wording does not depend on the run)."""
    ran = {k for k, r in result.stages.items() if r is not None and r.ok}
    p = result.problem
    if name == "paths":
        plan_kind = "time-optimal plan" if "optimal" in ran else "reference"
        against = [w for s, w in (("replay", "the open-loop replay"), ("track", "every controller on the plant"))
                   if s in ran]
        return (f"Joint positions (top) and velocities (bottom): the {plan_kind}"
                + (f" against {' and '.join(against)}" if against else ""))
    if name == "torques":
        return ("Joint torques of the plan" + (" and of every controller" if "track" in ran else "")
                + (", with the torque limits" if p.limits is not None else ""))
    if name == "errors":
        loops = [w for s, w in (("replay", "open loop"), ("track", "closed loop")) if s in ran]
        return f"Position error |q - q_d| against time, log scale ({' against '.join(loops)})"
    if name == "baselines":
        names = {"toppra": "path-constrained (TOPP-RA)", "ruckig": "kinematic (ruckig)"}
        chosen = [names[b] for b in p.spec.stages.optimal.baselines if b in names]
        return (f"Free-path optimum against the {' and '.join(chosen)} baseline{'s' if len(chosen) > 1 else ''}: "
                "joint paths (top) and torque over limit on the true dynamics (bottom)")
    return caption
