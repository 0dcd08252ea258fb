"""Figures from StageResults only, as SVG text (inlined in report.html, saved beside report.md)."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

plt.rcParams.update({"svg.fonttype": "none", "font.size": 9, "axes.grid": True, "grid.alpha": 0.3,
                     "figure.dpi": 100, "svg.hashsalt": "pipeline"})

STYLE = {"plan": dict(color="k", lw=1.6, label="plan (nominal)"),
         "open_loop": dict(color="tab:red", lw=1.2, ls="--", label="open loop, perturbed")}
PALETTE = ["tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:olive"]


def _svg(fig) -> str:
    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches="tight", metadata={"Date": None})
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


def _runs(results) -> list[tuple[str, object, dict]]:
    out = []
    if _plan(results) is not None:
        out.append(("plan", _plan(results).trajectories["plan"], STYLE["plan"]))
    if "replay" in results and results["replay"].ok:
        out.append(("open_loop", results["replay"].trajectories["open_loop"], STYLE["open_loop"]))
    if "track" in results and results["track"].ok:
        for k, (name, tr) in enumerate(results["track"].trajectories.items()):
            out.append((name, tr, dict(color=PALETTE[k % len(PALETTE)], lw=1.0, label=tr.label)))
    return out


def joint_paths(results, robot) -> str:
    """q and qd against time: plan, open loop, every controller, and the cubic for reference."""
    runs = _runs(results)
    n = robot.nq
    fig, axes = plt.subplots(2, n, figsize=(5.2 * n, 5.0), squeeze=False, sharex=True)
    cubic = _plan(results).trajectories.get("cubic")
    for i in range(n):
        for row, attr in enumerate(("q", "qd")):
            ax = axes[row, i]
            for name, tr, st in runs:
                ax.plot(tr.t, getattr(tr, attr)[:, i], **st)
            if cubic is not None:
                ax.plot(cubic.t, getattr(cubic, attr)[:, i], color="0.6", lw=1, ls=":", label=cubic.label)
            ax.set_ylabel(f"{'' if row == 0 else 'd/dt '}{robot.joint_names[i]} [{_unit(robot.JOINTS[i], row)}]")
        axes[-1, i].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.suptitle("Joint paths and velocities")
    return _svg(fig)


def torques(results, robot, limits) -> str:
    """Q(t) of the plan and of every controller, with the limits drawn."""
    runs = [r for r in _runs(results) if r[0] != "open_loop"]
    n = robot.nq
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 3.2), squeeze=False)
    for i in range(n):
        ax = axes[0, i]
        for name, tr, st in runs:
            ax.plot(tr.t, tr.Q[:, i], **st)
        if limits is not None:
            for s in (1, -1):
                ax.axhline(s * limits[i], color="r", lw=0.8, ls="-.", label="limit" if s == 1 else None)
        unit = "N m" if robot.JOINTS[i] == "revolute" else "N"
        ax.set_ylabel(f"Q{i + 1} [{unit}]")
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.suptitle("Joint torques (the open-loop replay applies the plan's torques unchanged)")
    return _svg(fig)


def errors(results, robot) -> str:
    """|e(t)| = |q - q_d| on a log scale: open loop against each controller."""
    n = robot.nq
    curves = []
    if "replay" in results and results["replay"].ok:
        curves.append((STYLE["open_loop"], results["replay"].extras["error"]))
    if "track" in results and results["track"].ok:
        for k, (name, e) in enumerate(results["track"].extras["errors"].items()):
            curves.append((dict(color=PALETTE[k % len(PALETTE)], lw=1.0,
                                label=results["track"].trajectories[name].label), e))
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 3.2), squeeze=False)
    t = _plan(results).trajectories["plan"].t
    for i in range(n):
        ax = axes[0, i]
        for st, e in curves:
            tt = t if len(t) == len(e) else np.linspace(0, t[-1], len(e))
            ax.semilogy(tt, np.maximum(np.abs(e[:, i]), 1e-16), **st)
        ax.set_ylabel(f"|e{i + 1}| [{_unit(robot.JOINTS[i], 0)}]")
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.suptitle("Tracking error against the plan")
    return _svg(fig)


def cartesian(results, robot) -> str | None:
    """End-effector path in the plane (multi-joint arms)."""
    runs = [r for r in _runs(results) if r[1].ee is not None]
    if not runs or robot.nq < 2:
        return None
    fig, ax = plt.subplots(figsize=(4.6, 4.2))
    for name, tr, st in runs:
        ax.plot(tr.ee[:, 0], tr.ee[:, 1], **st)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7)
    ax.set_title("End-effector path")
    return _svg(fig)


def all_figures(run) -> dict[str, tuple[str, str]]:
    """name -> (caption, svg) for every figure that the run's stages support."""
    res, p = run.results, run.problem
    out = {}
    if _plan(res) is not None and p.robot is not None:
        out["paths"] = ("Desired and actual joint paths and velocities", joint_paths(res, p.robot))
        out["torques"] = ("Torques with the limits drawn", torques(res, p.robot, p.limits))
        if ("replay" in res and res["replay"].ok) or ("track" in res and res["track"].ok):
            out["errors"] = ("Error curves", errors(res, p.robot))
        c = cartesian(res, p.robot)
        if c:
            out["cartesian"] = ("End-effector path", c)
    if "analysis" in res and res["analysis"].ok:
        for k, c in enumerate(res["analysis"].extras.get("curves", [])):
            out[f"analysis_{k + 1}"] = (c["title"], curve(c))
    return out


def curve(c: dict) -> str:
    """One analysis curve set: ``{'title', 'xlabel', 'ylabel', 'series': [(label, t, y, ls)], 'mark'}``."""
    fig, ax = plt.subplots(figsize=(5.2, 3.0))
    for k, (label, t, y, ls) in enumerate(c["series"]):
        ax.plot(t, y, ls=ls, color=PALETTE[k % len(PALETTE)], lw=1.3, label=label)
    if c.get("mark"):
        ax.plot(*c["mark"], "ko", ms=4, label=f"x({c['mark'][0]:g}) = {c['mark'][1]:.6g}")
    ax.set_xlabel(c["xlabel"])
    ax.set_ylabel(c["ylabel"])
    ax.set_title(c["title"])
    ax.legend(fontsize=7)
    return _svg(fig)
