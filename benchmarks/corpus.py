"""A seeded corpus of time-optimal tasks that no shipped problem resembles, its independent
reference times, and the optimal stage measured on it (issue 30, items 1-2; partial, see below).

    python benchmarks/corpus.py references --seed 0 --per-class 12   # rockit T per task -> benchmarks/corpus_references_seed0.json
    python benchmarks/corpus.py run --workers 2                       # the optimal stage per task -> results/corpus.{md,json}

Tasks (``draw``): the closed-form 1-DOF models (pendulum, inverted pendulum, mass-spring-damper)
and the planar 2R and PR arms, parameters drawn from the seed: masses, lengths, torque limits
from 0.2 % to 5x above the largest holding torque of the start and the goal, moves from 0.5 degrees
to beyond two full turns, non-zero start or goal velocities. Not yet in the corpus: the 3R/7R YAML
chains and the UR5 / Panda URDF tasks the issue names (their rockit references cost minutes each).

Reference T (``reference``): rockit (``benchmarks/rockit_ocp.py``: free final time, multiple shooting,
RK4, IPOPT), written apart from the pipeline's solver, on N = 100 and N = 200 intervals; the
reference is the N = 200 value and its error estimate |T_100 - T_200| (first order in h). A task
whose rockit solves do not both converge has no reference (listed as such). rockit solves one
local optimum from one guess: a pipeline T *below* the reference by more than its error is counted
(``T_below_reference``), not hidden.

Both steps run on a Dask LocalCluster of ``--workers`` processes (as ``pipeline sweep`` does), with a
progress bar; each task is independent, so the numbers do not depend on the worker count.
The stage's wall-time median and p95 per class (which the issue asks for) go to corpus_timing.json,
git-ignored like timing.json: committed results change only when the answers do.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
def refs_path(seed: int) -> Path:
    """The stored references of one seed's tasks (task ids repeat across seeds, so one file per seed)."""
    return ROOT / "benchmarks" / f"corpus_references_seed{seed}.json"
G = 9.81
CLASSES = ("pendulum", "inverted_pendulum", "mass_spring_damper", "planar_2r", "planar_pr", "chain_3r", "ur5")
ARMS = ("chain_3r", "ur5")  # costly references: their own, smaller count (--arm-tasks)
UR5 = "example-robot-data:ur_description/urdf/ur5_robot.urdf"


# ---- drawing tasks -------------------------------------------------------------------------------
def _move(rng, big: float) -> float:
    """A move in rad: small (0.5-5 deg), ordinary, or beyond one or two turns (``big`` scales it)."""
    kind = rng.choice(["small", "ordinary", "ordinary", "turn", "two turns"])
    deg = {"small": rng.uniform(0.5, 5), "ordinary": rng.uniform(20, 120),
           "turn": rng.uniform(360, 450), "two turns": rng.uniform(720, 800)}[kind]
    return float(np.radians(deg) * rng.choice([-1, 1]) * big)


def _margin(rng) -> float:
    """Torque limit / holding torque: tight (1.002-1.05) or ordinary (1.5-5)."""
    return float(rng.uniform(1.002, 1.05) if rng.random() < 0.3 else rng.uniform(1.5, 5.0))


def draw(cls: str, rng: np.random.Generator, index: int) -> dict:
    """One task of class ``cls`` as a problem document (stages: optimal only)."""
    rest = rng.random() < 0.8
    if cls in ("pendulum", "inverted_pendulum"):
        m, l_ = rng.uniform(0.3, 3.0), rng.uniform(0.3, 1.5)
        q0 = float(rng.uniform(-np.pi / 2, np.pi / 2))
        qf = q0 + _move(rng, 1.0)
        hold = m * G * l_  # the largest gravity torque of either model (sin or cos of the angle)
        params = {"m": round(m, 4), "l": round(l_, 4)}
        lim = [round(hold * _margin(rng), 4)]
        v0, vf = ([0.0], [0.0]) if rest else ([float(rng.uniform(-1, 1))], [0.0])
    elif cls == "mass_spring_damper":
        m, k, c = rng.uniform(0.5, 3.0), rng.uniform(0.0, 10.0), rng.uniform(0.0, 1.0)
        q0, qf = 0.0, float(rng.choice([-1, 1]) * rng.choice([rng.uniform(0.005, 0.05), rng.uniform(0.2, 2.0)]))
        params = {"m": round(m, 4), "c": round(c, 4), "k": round(k, 4)}
        lim = [round(max(k * abs(qf), 0.1) * _margin(rng), 4)]
        v0, vf = ([0.0], [0.0]) if rest else ([float(rng.uniform(-0.5, 0.5))], [0.0])
        return _doc(cls, index, {"model": cls, "params": params, "torque_limits": lim}, [q0], [qf], v0, vf)
    elif cls == "planar_2r":
        m1, m2, l1, l2 = (rng.uniform(0.5, 2.0) for _ in range(4))
        q0 = [float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(-2, 2))]
        qf = [q0[0] + _move(rng, 1.0), q0[1] + _move(rng, 0.5)]
        h1, h2 = (m1 + m2) * G * l1 + m2 * G * l2, m2 * G * l2  # the largest holding torques
        params = {"m1": round(m1, 4), "m2": round(m2, 4), "l1": round(l1, 4), "l2": round(l2, 4)}
        lim = [round(h1 * _margin(rng), 4), round(h2 * _margin(rng), 4)]
        v0, vf = ([0.0, 0.0], [0.0, 0.0]) if rest else (rng.uniform(-1, 1, 2).tolist(), [0.0, 0.0])
    else:  # planar_pr: a vertical prismatic joint (holds (m1 + m2) g) and a revolute joint
        m1, m2, l2 = rng.uniform(0.5, 2.0), rng.uniform(0.5, 2.0), rng.uniform(0.5, 1.5)
        q0 = [0.0, float(rng.uniform(-np.pi, np.pi))]
        qf = [float(rng.uniform(-1.0, 1.0)), q0[1] + _move(rng, 1.0)]
        params = {"m1": round(m1, 4), "m2": round(m2, 4), "l2": round(l2, 4)}
        lim = [round((m1 + m2) * G * _margin(rng), 4), round(m2 * G * l2 * _margin(rng), 4)]
        v0, vf = ([0.0, 0.0], [0.0, 0.0]) if rest else (rng.uniform(-0.5, 0.5, 2).tolist(), [0.0, 0.0])
    return _doc(cls, index, {"model": cls, "params": params, "torque_limits": lim}, q0, qf, v0, vf)


def draw_arm(cls: str, rng: np.random.Generator, index: int) -> dict:
    """A spatial 3R chain (yaw, pitch, pitch; drawn masses and lengths, limits drawn above the
    holding torques of start and goal) or the UR5 within its URDF's effort limits, rest to rest."""
    import pipeline

    if cls == "ur5":
        q0 = rng.uniform(-1.5, 1.5, 6)
        qf = q0 + rng.choice([-1, 1], 6) * rng.uniform(0.05, 1.2, 6)
        robot = {"model": "urdf", "urdf": UR5, "params": {"ee_frame": "tool0"}}
        return _doc(cls, index, robot, q0, qf, np.zeros(6), np.zeros(6))
    l1, l2, l3 = rng.uniform(0.3, 1.0, 3)
    m1, m2, m3 = rng.uniform(0.5, 3.0, 3)
    links = [{"type": "revolute", "axis": "z", "mass": round(m1, 4), "com": [0, 0, round(l1 / 2, 4)],
              "inertia": [0.01, 0.01, 0.01]},
             {"type": "revolute", "axis": "y", "origin": [0, 0, round(l1, 4)], "mass": round(m2, 4),
              "com": [round(l2 / 2, 4), 0, 0], "inertia": [0.01, 0.02, 0.02]},
             {"type": "revolute", "axis": "y", "origin": [round(l2, 4), 0, 0], "mass": round(m3, 4),
              "com": [round(l3, 4), 0, 0], "inertia": 0}]
    chain = {"links": links, "gravity": [0, 0, -9.81], "ee": [round(l3, 4), 0, 0]}
    q0 = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5), rng.uniform(-2, 2)])
    qf = q0 + np.array([_move(rng, 1.0), _move(rng, 0.3), _move(rng, 0.3)])
    probe = pipeline.load(_doc(cls, index, {"model": "chain", "chain": chain, "torque_limits": [1e6] * 3},
                               q0, qf, np.zeros(3), np.zeros(3)))
    hold = np.maximum.reduce([np.abs(probe.robot.inverse_dynamics(q, np.zeros(3), np.zeros(3))) for q in (q0, qf)])
    lim = [round(float(max(h, 0.5) * _margin(rng)), 4) for h in hold]
    return _doc(cls, index, {"model": "chain", "chain": chain, "torque_limits": lim}, q0, qf, np.zeros(3), np.zeros(3))


def _doc(cls, index, robot, q0, qf, v0, vf) -> dict:
    r = lambda v: [round(float(x), 6) for x in np.atleast_1d(v)]  # noqa: E731
    return {"title": f"corpus {cls} #{index}", "source": "benchmarks/corpus.py (seeded draw)", "robot": robot,
            "task": {"start": {"q": r(q0), "qd": r(v0)}, "goal": {"q": r(qf), "qd": r(vf)}},
            "stages": {"optimal": {}}}


def corpus(seed: int, per_class: int, arm_tasks: int = 0) -> list[dict]:
    """``per_class`` tasks of every closed-form class and ``arm_tasks`` of each arm class, drawn
    from ``seed`` (one generator per class: adding a class does not change the others' tasks)."""
    out = []
    for k, cls in enumerate(CLASSES):
        rng = np.random.default_rng([seed, k])
        count, fn = (arm_tasks, draw_arm) if cls in ARMS else (per_class, draw)
        out += [{"id": f"{cls}-{i:03d}", "class": cls, "doc": fn(cls, rng, i)} for i in range(count)]
    return out


# ---- the two measurements (run in Dask workers) -------------------------------------------------
def reference(task: dict) -> dict:
    """rockit's T on N = 100 and 200 (None where IPOPT did not converge)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import rockit_ocp

    import pipeline

    try:
        p = pipeline.load(task["doc"])
    except pipeline.InputError as exc:  # e.g. a limit below the holding torque of a pose on the way
        return {"id": task["id"], "method": "rockit", "error": str(exc).splitlines()[0][:200]}
    Ts, why = {}, []
    for N in (100, 200):
        r = rockit_ocp.solve(p.robot, p.x0, p.xf, p.limits, N=N, ipopt_options={"ipopt.max_iter": 3000})
        Ts[N] = r["T"] if r["success"] else None
        if not r["success"]:
            why.append(f"N={N}: {r['status']}")
    out = {"id": task["id"], "method": "rockit MultipleShooting RK4 M=2, N=100 and N=200, IPOPT",
           "T_100": Ts[100], "T_200": Ts[200]}
    if Ts[100] is not None and Ts[200] is not None:
        out["T_ref"], out["T_ref_error"] = Ts[200], abs(Ts[100] - Ts[200])
    else:
        out["error"] = "; ".join(why)
    return out


def measure(task: dict) -> dict:
    """The pipeline's optimal stage on one task: status, certified, T, feasible plan, stage time."""
    import pipeline

    try:
        p = pipeline.load(task["doc"])
    except pipeline.InputError as exc:
        return {"id": task["id"], "class": task["class"], "status": "input error", "message": str(exc)[:200]}
    tic = time.perf_counter()
    st = pipeline.run(p, stages=["optimal"]).stages["optimal"]
    wall = time.perf_counter() - tic
    out = {"id": task["id"], "class": task["class"], "status": st.status, "stage_s": wall,
           "message": st.message[:300]}
    plan = getattr(st, "plan", None)
    if plan is not None and st.status != "failed":
        traj = plan.trajectory
        within = bool(np.all(np.max(np.abs(traj.Q), axis=0) <= p.limits * (1 + 1e-6)))
        q, qd = traj.final()
        miss = float(np.max(np.abs(np.concatenate([q, qd]) - p.xf)))
        out.update(T=float(plan.T), certified=bool(plan.verdict is not None and plan.verdict.verified),
                   within_limits=within, goal_miss=miss, feasible_plan=within and miss < 1e-4)
    return out


def on_dask(fn, tasks: list[dict], workers: int, label: str) -> list[dict]:
    """``fn`` over ``tasks`` on a LocalCluster (localhost only, stopped here), with a progress bar."""
    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:
        futures = client.map(fn, tasks, pure=False)
        out = []
        for f in tqdm(as_completed(futures), total=len(futures), desc=label, unit="task"):
            out.append(f.result())
    return sorted(out, key=lambda r: r["id"])


# ---- the summary ----------------------------------------------------------------------------------
def summarize(rows: list[dict], refs: dict[str, dict]) -> tuple[dict, dict]:
    """Per class: tasks, fractions (0..1) feasible / ok / certified, T excess over the reference;
    and apart, the stage's wall-time median and p95 (not committed: they change with the machine)."""
    classes, timing = {}, {}
    for cls in CLASSES:
        rs = [r for r in rows if r["class"] == cls]
        if not rs:
            continue
        ex, below = [], 0
        for r in rs:
            ref = refs.get(r["id"], {})
            if "T" in r and ref.get("T_ref"):
                e = (r["T"] - ref["T_ref"]) / ref["T_ref"]
                ex.append(e)
                below += e < -(ref["T_ref_error"] / ref["T_ref"]) - 1e-9
        s = np.array([r["stage_s"] for r in rs if "stage_s" in r])
        frac = lambda k: sum(bool(r.get(k)) for r in rs) / len(rs)  # noqa: E731
        classes[cls] = {
            "tasks": len(rs), "feasible_plan": frac("feasible_plan"),
            "status_ok": sum(r["status"] == "ok" for r in rs) / len(rs), "certified": frac("certified"),
            "with_reference": len(ex), "T_below_reference": below,
            "T_excess_median": float(np.median(ex)) if ex else None,
            "T_excess_p95": float(np.percentile(ex, 95)) if ex else None,
            "T_excess_max": float(np.max(ex)) if ex else None}
        timing[cls] = {"stage_s_median": float(np.median(s)) if len(s) else None,
                       "stage_s_p95": float(np.percentile(s, 95)) if len(s) else None}
    return classes, timing


def markdown(summary: dict, rows: list[dict], meta: dict) -> str:
    pct = lambda v: "-" if v is None else f"{100 * v:.1f} %"  # noqa: E731
    ex = lambda v: "-" if v is None else f"{100 * v:+.3f} %"  # noqa: E731
    lines = ["# The optimal stage on a seeded task corpus", "",
             f"Generated by `python benchmarks/corpus.py run` (seed {meta['seed']}, {meta['per_class']} tasks per "
             f"closed-form class, {meta['arm_tasks']} per arm class; references: {meta['reference_method']}, "
             f"stored in benchmarks/corpus_references_seed{meta['seed']}.json). T excess = (T - T_ref) / T_ref over the tasks with a "
             "reference; 'below ref': tasks whose T is below the reference by more than the reference's own "
             "error (rockit found a worse local optimum). The stage's wall times are in corpus_timing.json "
             "beside this file, not committed (committed results change only when the answers do).", "",
             "| class | tasks | feasible plan | status ok | certified | with ref | below ref | T excess median | "
             "p95 | max |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for cls, c in summary.items():
        lines.append(f"| {cls} | {c['tasks']} | {pct(c['feasible_plan'])} | {pct(c['status_ok'])} | "
                     f"{pct(c['certified'])} | {c['with_reference']} | {c['T_below_reference']} | "
                     f"{ex(c['T_excess_median'])} | {ex(c['T_excess_p95'])} | {ex(c['T_excess_max'])} |")
    lines += ["", "## Every task", "", "| task | status | certified | T [s] | T_ref [s] | ref error [s] | message |",
              "|---|---|---|---:|---:|---:|---|"]
    for r in rows:
        ref = meta["refs"].get(r["id"], {})
        t = "-" if r.get("T") is None else f"{r['T']:.8f}"
        tr = "-" if ref.get("T_ref") is None else f"{ref['T_ref']:.8f}"
        te = "-" if ref.get("T_ref_error") is None else f"{ref['T_ref_error']:.1e}"
        msg = r["message"][:140].replace("|", "/") or "-"
        lines.append(f"| {r['id']} | {r['status']} | {r.get('certified', '-')} | {t} | {tr} | {te} | {msg} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("step", choices=["references", "run"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--per-class", type=int, default=12)
    ap.add_argument("--arm-tasks", type=int, default=0, help="tasks per arm class (3R chain, UR5)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "results")
    a = ap.parse_args(argv)
    tasks = corpus(a.seed, a.per_class, a.arm_tasks)
    if a.step == "references":
        refs = on_dask(reference, tasks, a.workers, "rockit references")
        refs_file = refs_path(a.seed)
        old = {r["id"]: r for r in json.loads(refs_file.read_text())["references"]} if refs_file.exists() else {}
        old.update({r["id"]: r for r in refs})  # a second call for more classes keeps the first's
        refs_file.write_text(json.dumps({"seed": a.seed, "references": sorted(old.values(), key=lambda r: r["id"])},
                                   indent=1) + "\n")
        print(f"{sum('T_ref' in r for r in refs)} of {len(refs)} references -> {refs_file}")
        return 0
    stored = json.loads(refs_path(a.seed).read_text()) if refs_path(a.seed).exists() else {"references": []}
    refs = {r["id"]: r for r in stored["references"]}
    rows = on_dask(measure, tasks, a.workers, "optimal stage")
    summary, timing = summarize(rows, refs)
    meta = {"seed": a.seed, "per_class": a.per_class, "arm_tasks": a.arm_tasks,
            "reference_method": next((r["method"] for r in refs.values() if "method" in r), "none stored")}
    a.out.mkdir(parents=True, exist_ok=True)
    machine = f"{platform.machine()}, {_cores()} usable cores"
    (a.out / "corpus_timing.json").write_text(json.dumps({"machine": machine, "classes": timing,
                                                          "tasks": {r["id"]: r.get("stage_s") for r in rows}},
                                                         indent=1) + "\n")
    for r in rows:  # committed results carry no wall time
        r.pop("stage_s", None)
    (a.out / "corpus.json").write_text(json.dumps({**meta, "classes": summary, "tasks": rows}, indent=1,
                                                  default=_plain) + "\n")
    text = markdown(summary, rows, {**meta, "refs": refs})
    (a.out / "corpus.md").write_text(text)
    print(text)
    return 0


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _plain(v):
    return None if isinstance(v, float) and not math.isfinite(v) else float(v)


if __name__ == "__main__":
    sys.exit(main())
