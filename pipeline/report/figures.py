"""Figures from StageResults only, as SVG text (inlined in report.html, saved beside report.md).

Every figure is sized for a ~1100 px wide page, with its legend outside the axes so that no
curve hides under it; curves that coincide (a controller tracking the plan exactly) are told
apart by line style as well as colour.
"""

from __future__ import annotations

import functools
import io
from typing import TYPE_CHECKING, Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import LogLocator, NullLocator  # noqa: E402

if TYPE_CHECKING:
    from pipeline.sim.trajectory import Trajectory

plt.rcParams.update({"svg.fonttype": "none", "font.size": 10, "axes.grid": True, "grid.alpha": 0.3,
                     "legend.fontsize": 9, "figure.dpi": 100, "svg.hashsalt": "pipeline",
                     "axes.titlesize": 10})

STYLE = {"plan": dict(color="k", lw=2.2, label="plan (nominal model)"),
         "open_loop": dict(color="tab:red", lw=1.5, ls="--", label="open loop on the perturbed plant")}
PALETTE = ["tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:olive"]
DASHES = ["-", (0, (5, 2)), (0, (1, 1.5)), (0, (6, 2, 1, 2)), (0, (3, 1, 1, 1)), "-"]
WIDTH = 11.0  # inches at 100 dpi ~ the page width


def _svg(fig) -> str:
    for ax in fig.axes:  # at most 6 major ticks a linear axis: each tick is a handful of artists to draw
        for axis in ("x", "y"):
            if getattr(ax, f"get_{axis}scale")() == "linear":
                ax.locator_params(axis=axis, nbins=6)
            else:  # log: a label every few decades, no minor ticks (72 of them over nine decades)
                getattr(ax, f"{axis}axis").set_major_locator(LogLocator(numticks=7))
                getattr(ax, f"{axis}axis").set_minor_locator(NullLocator())
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None})  # fixed margins: one draw, not two
    plt.close(fig)
    text = buf.getvalue()
    return text[text.index("<svg"):]


def _unit(kind: str, order: int) -> str:
    base = "rad" if kind == "revolute" else "m"
    return base + ("" if order == 0 else "/s" if order == 1 else "/s^2")


def _plan(results):
    """The StageResult that provides the plan (optimal or reference), or None."""
    for k in ("optimal", "reference"):
        if k in results and results[k].ok:
            return results[k]
    return None


def _controller_style(k: int, label: str) -> dict:
    return dict(color=PALETTE[k % len(PALETTE)], lw=1.4, ls=DASHES[(k + 1) % len(DASHES)], label=label)


def _runs(results, settle: bool = True) -> list[tuple[str, Trajectory, dict]]:
    """(name, trajectory, line style) of the plan, the open-loop replay and every controller;
    ``settle``: each run's settle window after T too, in its run's style, without a legend entry."""
    out = []
    plan = _plan(results)
    if plan is not None:
        out.append(("plan", plan.trajectories["plan"], STYLE["plan"]))
    if "replay" in results and results["replay"].ok:
        out.append(("open_loop", results["replay"].trajectories["open_loop"], STYLE["open_loop"]))
    if "track" in results and results["track"].ok:
        for k, (name, tr) in enumerate(results["track"].trajectories.items()):
            out.append((name, tr, _controller_style(k, tr.label)))
    if settle:
        windows = _settle_windows(results)
        out += [(name, windows[name], st | {"label": "_settle"}) for name, _, st in list(out) if name in windows]
    return out


def _settle_windows(results) -> dict:
    """name -> settle-window Trajectory [T, T + S] of the replay and of every controller."""
    out: dict = {}
    for k in ("replay", "track"):
        if k in results and results[k].ok:
            out.update(getattr(results[k], "settle", {}) or {})
    return out


def _mark_T(axes, results) -> None:
    """A vertical line at T on every panel when the runs go on into a settle window."""
    plan = _plan(results)
    if plan is None or not _settle_windows(results):
        return
    T = float(plan.trajectories["plan"].breaks[-1])
    for ax in np.ravel(axes):
        if ax.get_visible():
            ax.axvline(T, color="0.35", lw=1.0, ls=(0, (2, 2)), label="T: end of the plan; the settle window after it")


def _legend_below(fig, axes, ncol=3):
    handles, labels = [], []
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    rows = 1 + (len(labels) - 1) // ncol
    height = fig.get_size_inches()[1]
    # fixed margins instead of tight_layout (which costs ~0.2 s a figure); savefig crops the rest
    bottom = (0.55 + 0.22 * rows) / height
    fig.subplots_adjust(left=0.08, right=0.98, top=0.97, bottom=bottom, hspace=0.28, wspace=0.28)
    fig.legend(handles, labels, loc="lower center", ncol=min(ncol, max(len(labels), 1)), frameon=False,
               bbox_to_anchor=(0.5, 0.0))


MAX_COLUMNS = 4  # joints side by side; more joints wrap into further rows of panels


def _joint_panels(n: int, kinds: int, height: float):
    """(fig, axes array for _legend_below, panel(i, k) -> the axes of joint i, quantity k).

    Up to MAX_COLUMNS joints are columns and the ``kinds`` quantities rows; a 6- or 7-joint arm
    wraps into blocks of rows, so every panel stays readable."""
    cols = min(n, MAX_COLUMNS)
    blocks = -(-n // cols)
    fig, axes = plt.subplots(kinds * blocks, cols, figsize=(WIDTH, height * blocks), squeeze=False,
                             sharex="col" if blocks == 1 else False)
    for j in range(n, blocks * cols):  # unused panels of the last block
        for k in range(kinds):
            axes[(blocks - 1) * kinds + k, j % cols].set_visible(False)
    return fig, axes, lambda i, k: axes[(i // cols) * kinds + k, i % cols]


def joint_paths(results, robot) -> str:
    """q and qd against time: plan, open loop, every controller, and the cubic for reference."""
    runs = _runs(results)
    n = robot.nq
    fig, axes, panel = _joint_panels(n, 2, 6.2)
    cubic = _plan(results).trajectories.get("cubic")
    for i in range(n):
        for row, attr in enumerate(("q", "qd")):
            ax = panel(i, row)
            for name, tr, st in runs:
                ax.plot(tr.t, getattr(tr, attr)[:, i], **st)
            if cubic is not None:
                ax.plot(cubic.t, getattr(cubic, attr)[:, i], color="0.55", lw=1.2, ls=":", label=cubic.label)
            sym = robot.joint_names[i] if row == 0 else f"d{robot.joint_names[i]}/dt"
            ax.set_ylabel(f"{sym} [{_unit(robot.JOINTS[i], row)}]")
        panel(i, 1).set_xlabel("t [s]")
    _mark_T(axes, results)
    _legend_below(fig, axes)
    return _svg(fig)


def torques(results, robot, limits) -> str:
    """Q(t) of the plan and of every controller, with the limits drawn (if any)."""
    runs = [r for r in _runs(results) if r[0] != "open_loop"]
    n = robot.nq
    fig, axes, panel = _joint_panels(n, 1, 3.8)
    for i in range(n):
        ax = panel(i, 0)
        for name, tr, st in runs:
            ax.plot(tr.t, tr.Q[:, i], **st)
        if limits is not None:
            for s in (1, -1):
                ax.axhline(s * limits[i], color="r", lw=1.0, ls="-.", label="torque limit" if s == 1 else None)
        unit = "N m" if robot.JOINTS[i] == "revolute" else "N"
        ax.set_ylabel(f"Q{i + 1} [{unit}]")
        ax.set_xlabel("t [s]")
    _mark_T(axes, results)
    _legend_below(fig, axes)
    return _svg(fig)


ON_LIMIT = 1e-3  # |qd| / v above 1 - this: the joint rides its velocity limit (the shaded arcs)


def velocity_arcs(results, robot, vel) -> str | None:
    """The plan's qd_i / v_i against time, the limits drawn and the velocity arcs shaded (where the
    joint rides its limit); None without a plan."""
    plan = _plan(results)
    tr = None if plan is None else plan.trajectories.get("plan")
    if tr is None:
        return None
    n = robot.nq
    fig, axes, panel = _joint_panels(n, 1, 3.4)
    for i in range(n):
        ax, r = panel(i, 0), tr.qd[:, i] / vel[i]
        ax.plot(tr.t, r, color=PALETTE[0], lw=1.6, label="plan")
        ax.fill_between(tr.t, -1, 1, where=np.abs(r) >= 1 - ON_LIMIT, color="tab:orange", alpha=0.25, lw=0,
                        label="on the velocity limit")
        for sgn in (1, -1):
            ax.axhline(sgn, color="r", lw=1.0, ls="-.", label="velocity limit" if sgn == 1 else None)
        ax.set_ylabel(f"d{robot.joint_names[i]}/dt / v{i + 1}")
        ax.set_xlabel("t [s]")
    _legend_below(fig, axes)
    return _svg(fig)


def errors(results, robot, q_goal=None) -> str:
    """|e(t)| = |q - q_d| on a log scale: open loop against each controller; after T, in a
    settle window, e = q - q_goal (``q_goal`` (n,), the task's goal)."""
    n = robot.nq
    curves = []
    windows = _settle_windows(results) if q_goal is not None else {}
    if "replay" in results and results["replay"].ok:
        curves.append((STYLE["open_loop"], results["replay"].trajectories["open_loop"].t,
                       results["replay"].errors["open_loop"]))
    if "track" in results and results["track"].ok:
        for k, (name, e) in enumerate(results["track"].errors.items()):
            tr = results["track"].trajectories[name]
            curves.append((_controller_style(k, tr.label), tr.t, e))
    names = (["open_loop"] if "replay" in results and results["replay"].ok else []) + (
        list(results["track"].errors) if "track" in results and results["track"].ok else [])
    curves += [(st | {"label": "_settle"}, windows[name].t, windows[name].q - np.asarray(q_goal, float))
               for name, (st, _, _) in zip(names, list(curves)) if name in windows]
    fig, axes, panel = _joint_panels(n, 1, 3.8)
    for i in range(n):
        ax = panel(i, 0)
        top = max((np.max(np.abs(e[:, i])) for _, _, e in curves), default=1.0)
        floor = max(top * 1e-9, 1e-14)  # e(0) = 0 exactly; do not spend the axis on round-off
        for st, t, e in curves:
            ax.semilogy(t, np.maximum(np.abs(e[:, i]), floor), **st)
        ax.set_ylim(bottom=floor)
        ax.set_ylabel(f"|e{i + 1}| [{_unit(robot.JOINTS[i], 0)}]")
        ax.set_xlabel("t [s]")
    if windows:
        _mark_T(axes, results)
    _legend_below(fig, axes)
    return _svg(fig)


def margin_tradeoff(tradeoff: dict, limits) -> str:
    """T, the norm of the final position error and the peak torque / limit per joint against the margin."""
    rows = tradeoff["rows"]
    m = np.array([r["margin"] for r in rows], float)
    T = np.array([r["T"] for r in rows], float)
    e = np.array([np.linalg.norm(np.atleast_1d(r["final_error_q"])) for r in rows], float)
    peak = np.array([np.atleast_1d(r["peak_torque"]) for r in rows], float)
    fig, axes = plt.subplots(1, 3, figsize=(WIDTH, 3.4), layout="constrained")
    axes[0].plot(m, T, "o-", color="k")
    axes[0].set_ylabel("T [s]")
    axes[1].semilogy(m, np.maximum(e, 1e-16), "o-", color=PALETTE[0])
    axes[1].set_ylabel(f"|e(T)| ({tradeoff['controller']})")
    for i in range(peak.shape[1]):
        ratio = peak[:, i] / (limits[i] if limits is not None else 1.0)
        axes[2].plot(m, ratio, marker="o", color=PALETTE[i % len(PALETTE)], ls=DASHES[i % len(DASHES)], label=f"joint {i + 1}")
    if limits is not None:
        axes[2].axhline(1.0, color="tab:red", lw=1, ls=":", label="limit")
    axes[2].set_ylabel("peak |Q| / limit" if limits is not None else "peak |Q|")
    axes[2].legend(loc="best")
    for ax in axes:
        ax.set_xlabel("margin m")
    return _svg(fig)


def cartesian(results, robot) -> str | None:
    """End-effector path in the plane (multi-joint arms)."""
    paths = [(tr.ee, st) for _, tr, st in _runs(results, settle=False) if tr.ee is not None]
    if not paths or robot.nq < 2:
        return None
    if paths[0][0].shape[1] == 3:
        return _cartesian_3d(paths)
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    for ee, st in paths:
        ax.plot(ee[:, 0], ee[:, 1], **st)
        ax.plot(ee[-1, 0], ee[-1, 1], "o", color=st["color"], ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    _legend_below(fig, [ax], ncol=2)
    return _svg(fig)


def _cartesian_3d(paths: list[tuple[np.ndarray, dict]]) -> str:
    """Spatial end-effector paths ((N, 3) each, with their line styles) as three projections
    (top, front, side views)."""
    fig, axes = plt.subplots(1, 3, figsize=(WIDTH, 4.2), squeeze=False)
    for ax, (a, b) in zip(axes[0], ((0, 1), (0, 2), (1, 2))):
        for ee, st in paths:
            ax.plot(ee[:, a], ee[:, b], **st)
            ax.plot(ee[-1, a], ee[-1, b], "o", color=st["color"], ms=4)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{'xyz'[a]} [m]")
        ax.set_ylabel(f"{'xyz'[b]} [m]")
    _legend_below(fig, axes, ncol=2)
    return _svg(fig)


def baselines(results, robot, limits) -> str | None:
    """Free-path optimum vs path-constrained (TOPP-RA) vs kinematic (ruckig): joint paths and
    the torque each needs on the true dynamics, as a fraction of the limit."""
    opt, bl = results.get("optimal"), results.get("baselines")
    if opt is None or not opt.ok or bl is None or not bl.ok:
        return None
    runs = [("optimum", opt.trajectories["plan"], STYLE["plan"] | {"label": "free-path optimum (bang-bang)"})]
    for k, b in enumerate(bl.baselines):
        if b.traj is not None:
            runs.append((b.name, b.traj, _controller_style(k, f"{b.name} (T = {b.T:.4f} s)")))
    n = robot.nq
    fig, axes = plt.subplots(2, n, figsize=(WIDTH, 6.2), squeeze=False)
    for i in range(n):
        for name, tr, st in runs:
            axes[0, i].plot(tr.t, tr.q[:, i], **st)
            axes[1, i].plot(tr.t, tr.Q[:, i] / limits[i], **st)
        axes[0, i].set_ylabel(f"{robot.joint_names[i]} [{_unit(robot.JOINTS[i], 0)}]")
        axes[1, i].set_ylabel(f"Q{i + 1} / Qmax{i + 1}")
        for s in (1, -1):
            axes[1, i].axhline(s, color="r", lw=1.0, ls="-.", label="torque limit" if s == 1 else None)
        axes[1, i].set_xlabel("t [s]")
    _legend_below(fig, axes, ncol=2)
    return _svg(fig)


def curve(c: dict) -> str:
    """One analysis curve set: ``{'title', 'xlabel', 'ylabel', 'series': [(label, t, y, ls)], 'mark'}``."""
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    for k, (label, t, y, ls) in enumerate(c["series"]):
        ax.plot(t, y, ls=ls, color=PALETTE[k % len(PALETTE)], lw=1.8 if k == 0 else 1.3, label=label)
    if c.get("mark"):
        ax.plot(*c["mark"], "ko", ms=5, label=f"x({c['mark'][0]:g}) = {c['mark'][1]:.6g}")
    ax.set_xlabel(c["xlabel"])
    ax.set_ylabel(c["ylabel"])
    ax.legend(loc="best")
    fig.subplots_adjust(left=0.1, right=0.98, top=0.95, bottom=0.15)
    return _svg(fig)


def all_figures(run, ready_only: bool = False, done: dict | None = None) -> dict[str, tuple[str, str]]:
    """name -> (caption, svg) for every figure that the run's stages support, in report order.

    ``ready_only``: skip the figures of stages still running in the background (``run.ready``);
    ``done``: figures rendered earlier, reused as they are."""
    res, p = {k: v for k, v in run.stages.items() if v is not None}, run.problem
    done = done or {}
    # (name, the stages it needs ready, caption, render -> svg or None when there is nothing to draw)
    jobs: list[tuple[str, tuple[str, ...], str, Callable[[], str | None]]] = []
    if _plan(res) is not None and p.robot is not None:
        plan_kind = "time-optimal plan" if "optimal" in res else "reference"
        windows = _settle_windows(res)
        after = (f"; after T (dashed vertical line) the runs go on for their settle window of "
                 f"{max(float(w.t[-1] - w.t[0]) for w in windows.values()):g} s holding the goal") if windows else ""
        jobs.append(("paths", (), f"Joint positions (top) and velocities (bottom): the {plan_kind} against the "
                     "open-loop replay and every controller on the plant" + after, lambda: joint_paths(res, p.robot)))
        jobs.append(("torques", (), "Joint torques of the plan and of every controller" +
                     (", with the torque limits" if p.limits is not None else "") + after,
                     lambda: torques(res, p.robot, p.limits)))
        if ("replay" in res and res["replay"].ok) or ("track" in res and res["track"].ok):
            jobs.append(("errors", (), "Position error |q - q_d| against time, log scale (open loop against "
                         "closed loop)" + (after + " (there e = q - q_goal)" if after else ""),
                         lambda: errors(res, p.robot, p.qf)))
        if ("optimal" in res and res["optimal"].ok and (res["optimal"].summary or {}).get("state_limits")
                and getattr(p, "velocity_limits", None) is not None):
            vel = np.asarray(p.velocity_limits, float)
            jobs.append(("velocity_arcs", (), "Velocity arcs: each joint's plan speed over its velocity limit, "
                         f"shaded where it rides the limit (within {ON_LIMIT:g})",
                         lambda: velocity_arcs(res, p.robot, vel)))
        spatial = getattr(p.robot, "planar", True) is False
        jobs.append(("cartesian", (), ("End-effector path: top (x-y), front (x-z) and side (y-z) views"
                                       if spatial else "End-effector path in the plane")
                     + "; dots mark the positions at the final time",
                     lambda: cartesian(res, p.robot)))
        if p.limits is not None and "baselines" in run.stages:
            jobs.append(("baselines", ("baselines",), "Free-path optimum against path-constrained (TOPP-RA) and "
                         "kinematic (ruckig) baselines: joint paths (top) and torque over limit on the true "
                         "dynamics (bottom)", lambda: baselines(res, p.robot, p.limits)))
    tradeoff = res["track"].summary.get("margin_tradeoff") if "track" in res and res["track"].ok else None
    if tradeoff and tradeoff.get("rows"):
        jobs.append(("margin_tradeoff", (), "Torque margin trade-off: plan duration T, final tracking error "
                     f"|e(T)| and peak torque / limit of controller {tradeoff['controller']} against the margin m "
                     "(plan with (1 - m) x limits, controller with the full limits)",
                     lambda: margin_tradeoff(tradeoff, p.limits)))
    if "analysis" in res and res["analysis"].ok:
        for k, c in enumerate(res["analysis"].curves):
            jobs.append((f"analysis_{k + 1}", (), c["title"], functools.partial(curve, c)))
    out = {}
    for name, needs, caption, render in jobs:
        if name in done:
            out[name] = done[name]
        elif not (ready_only and not all(run.ready(s) for s in needs)):
            svg = render()
            if svg:
                out[name] = (caption, svg)
    return out
