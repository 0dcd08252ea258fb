"""A seeded corpus of time-optimal tasks that no shipped problem resembles, its independent
reference times, and the optimal stage measured on it (issue 30, items 1, 2 and 7).

    nice -n 19 python benchmarks/corpus.py references --workers 1   # rockit T per task -> benchmarks/corpus_references_seed0.json
    python benchmarks/corpus.py run --workers 2                      # the optimal stage per task -> results/corpus.{md,json}

Tasks (300 from one seed by default: 40 per closed-form class, 25 per arm class). ``draw``: the
closed-form 1-DOF models (pendulum, inverted pendulum, mass-spring-damper) and the planar 2R and PR
arms, parameters drawn: masses, lengths, torque limits from 0.2 % to 5x above the largest holding
torque, moves from 0.5 degrees to beyond two full turns, non-zero start velocities. ``draw_arm``: a
3R and a 7R YAML chain (drawn masses and lengths), the UR5 and the Panda of example-robot-data;
half torque-only, half within velocity and position limits (the URDF's, a chain's drawn), with
payloads, moving starts or goals, goals near a position limit, small moves and turns (see there).
One generator per class (``[seed, class index]``): adding a class or tasks leaves the others' tasks.

Reference T (``reference``): rockit (``benchmarks/rockit_ocp.py``: free final time, multiple shooting,
RK4, IPOPT), written apart from the pipeline's solver, on N = 100 and N = 200 intervals, within the
task's limits (velocity and position limits at rockit's nodes); the reference is the N = 200 value
and its error estimate |T_100 - T_200| (first order in h). IPOPT is bounded by its iteration count
only; a task whose solves do not both converge has no reference, stored with the reason. rockit
solves one local optimum from one guess: a pipeline T *below* the reference by more than its error is
counted (``T_below_reference``), not hidden. ``references`` skips the tasks already stored and
rewrites the file after every finished task (cheapest classes first): stopped, it resumes.

Both steps run on a Dask LocalCluster of ``--workers`` processes (as ``pipeline sweep`` does) or on
the cluster at ``--scheduler ADDRESS`` (its workers need this checkout at the same path), with a
progress bar; each task is independent, so the numbers do not depend on the worker count.
``run`` stores each row as it ends (results/.corpus_partial_seed<seed>.json, git-ignored): stopped,
the next ``run`` at the same commit measures only the tasks not yet stored.
The stage's wall-time median and p95 per class (which the issue asks for) go to corpus_timing.json,
git-ignored like timing.json: committed results change only when the answers do.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import math
import os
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
# the order fixes each class's generator ([seed, index]): new classes go at the end
CLASSES = ("pendulum", "inverted_pendulum", "mass_spring_damper", "planar_2r", "planar_pr", "chain_3r", "ur5",
           "chain_7r", "panda")
ARMS = ("chain_3r", "ur5", "chain_7r", "panda")  # costly references: their own, smaller count (--arm-tasks)
COST = ("pendulum", "inverted_pendulum", "mass_spring_damper", "planar_pr", "planar_2r", "chain_3r", "ur5",
        "panda", "chain_7r")  # the references' order: cheapest first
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


PANDA = "example-robot-data:panda_description/urdf/panda.urdf"
URDFS = {"ur5": {"model": "urdf", "urdf": UR5, "params": {"ee_frame": "tool0"}},
         "panda": {"model": "urdf", "urdf": PANDA, "params": {"ee_frame": "panda_hand"},
                   "locked_joints": {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}}}
PAYLOAD = {"chain_3r": 2.0, "chain_7r": 1.0, "ur5": 5.0, "panda": 3.0}  # kg, the largest drawn
CHAIN_7R_AXES = ("z", "y", "z", "y", "z", "y", "x")  # an anthropomorphic 7R: shoulder, elbow, wrist


def _chain(cls: str, rng: np.random.Generator) -> dict:
    """A 3R (yaw, pitch, pitch) or 7R chain: link lengths and masses drawn, rod-like inertias."""
    if cls == "chain_3r":
        axes, ls, ms = ("z", "y", "y"), rng.uniform(0.3, 1.0, 3), rng.uniform(0.5, 3.0, 3)
    else:
        axes, ls, ms = CHAIN_7R_AXES, rng.uniform(0.1, 0.45, 7), rng.uniform(0.3, 2.5, 7)
    links, prev = [], 0.0
    for ax, l_, m in zip(axes, ls, ms):
        rod = m * l_ ** 2 / 12  # a slender rod along the link's z axis
        links.append({"type": "revolute", "axis": ax, "origin": [0, 0, round(prev, 4)], "mass": round(m, 4),
                      "com": [0, 0, round(l_ / 2, 4)],
                      "inertia": [round(rod + 1e-3, 6), round(rod + 1e-3, 6), 1e-3]})
        prev = l_
    return {"links": links, "gravity": [0, 0, -9.81], "ee": [0, 0, round(prev, 4)]}


def _arm_moves(cls: str, rng: np.random.Generator, n: int) -> np.ndarray:
    """The move of every joint, by a kind drawn for the task: small (0.5-5 deg each), ordinary
    (10-90 deg each), or one joint turned beyond one or two full turns (chains; the UR5's +-2 pi
    joints fit one turn and a bit, the Panda's none), the others ordinary."""
    turns = {"chain_3r": (0,), "chain_7r": (0, 2, 4, 6), "ur5": (0, 3, 4, 5), "panda": ()}[cls]
    kinds = ["small", "ordinary", "ordinary", "ordinary"] + (["turn"] if turns else []) + \
        (["two turns"] if cls[:5] == "chain" else [])
    kind = rng.choice(kinds)
    deg = rng.uniform(0.5, 5.0, n) if kind == "small" else rng.uniform(10, 90, n)
    if kind in ("turn", "two turns"):
        deg[rng.choice(turns)] = rng.uniform(362, 420) if kind == "turn" else rng.uniform(722, 760)
    return np.radians(deg) * rng.choice([-1, 1], n)


@functools.lru_cache(maxsize=None)
def _urdf_limits(cls: str) -> tuple[np.ndarray, np.ndarray]:
    """The URDF's <limit lower upper> (n, 2) and <limit velocity> (n,), read by the pipeline's loader."""
    import pipeline

    n = {"ur5": 6, "panda": 7}[cls]
    p = pipeline.load(_doc(cls, 0, URDFS[cls], np.zeros(n), np.full(n, 0.1), None, None,
                           optimal={"state_limits": False}))
    return p.position_limits, p.velocity_limits


def draw_arm(cls: str, rng: np.random.Generator, index: int) -> dict:
    """One arm task: a 3R or 7R YAML chain (drawn masses and lengths) or the UR5 / Panda URDF.

    Half the tasks are torque-only (``stages.optimal.state_limits: false``), half within velocity
    and position limits (the URDF's; a chain's drawn). Drawn apart: a payload at the end effector
    (``robot.params.payload``, the nominal model carries it), a moving start or goal, a goal near a
    position limit. Chain torque limits: 0.2-5 % or 1.5-5 x above the largest holding torque on the
    straight path from start to goal (so a slow motion along it is feasible); URDF arms: the URDF's."""
    import pipeline

    limited = bool(rng.random() < 0.5)
    payload = round(float(rng.uniform(0.1, 1.0) * PAYLOAD[cls]), 3) if rng.random() < 0.35 else 0.0
    moving = rng.choice(["rest", "rest", "rest", "start", "goal"])
    near = bool(limited and rng.random() < 0.4)
    if cls in URDFS:
        robot = json.loads(json.dumps(URDFS[cls]))
        if payload:
            robot["params"]["payload"] = payload
        pos, vel = _urdf_limits(cls)
    else:
        chain = _chain(cls, rng)
        robot = {"model": "chain", "chain": chain, **({"params": {"payload": payload}} if payload else {})}
        n = len(chain["links"])
        pos, vel = np.column_stack([np.full(n, -np.inf), np.full(n, np.inf)]), rng.uniform(1.0, 4.0, n)
    n = len(pos)
    bounded = np.isfinite(pos[:, 0])
    finite = np.where(np.isfinite(pos), pos, 0.0)
    span = np.where(bounded, finite[:, 1] - finite[:, 0], 2 * np.pi)
    mid = np.where(bounded, (finite[:, 0] + finite[:, 1]) / 2, 0.0)
    move = _arm_moves(cls, rng, n)
    # the start: where the move fits within the joint's range (URDF arms), else anywhere in (-pi, pi)
    room = np.maximum(span - np.abs(move) - 0.1 * span, 0.0)
    lo_start = mid - span / 2 + 0.05 * span + np.maximum(-move, 0)
    q0 = lo_start + rng.uniform(0, 1, n) * room
    q0 = np.where(bounded, q0, rng.uniform(-np.pi, np.pi, n))
    qf = q0 + move
    if cls == "ur5" or cls == "panda":
        qf = np.clip(qf, pos[:, 0] + 0.02 * span, pos[:, 1] - 0.02 * span)  # moves wider than the range
    j_near = int(rng.integers(n))
    gap = float(rng.uniform(0.002, 0.03))  # of the joint's range (a chain: rad)
    v0, vf = np.zeros(n), np.zeros(n)
    side = rng.uniform(-0.4, 0.4, n) * vel  # within the velocity limits
    if moving == "start":
        v0 = side
    elif moving == "goal":
        vf = side
    if not limited:
        vel_out, pos_out = None, None
    elif cls in URDFS:
        vel_out, pos_out = None, None  # the URDF's own
        if near:  # the goal this close to the nearer limit of one joint, the start left where it was
            hi_side = qf[j_near] > mid[j_near]
            qf[j_near] = (pos[j_near, 1] - gap * span[j_near]) if hi_side else (pos[j_near, 0] + gap * span[j_near])
    else:  # a chain's limits: around the move, one joint's limit just beyond the goal
        margin = rng.uniform(0.2, 1.0, (n, 2))
        pos_out = np.column_stack([np.minimum(q0, qf) - margin[:, 0], np.maximum(q0, qf) + margin[:, 1]])
        if near:
            if qf[j_near] >= q0[j_near]:
                pos_out[j_near, 1] = qf[j_near] + gap
            else:
                pos_out[j_near, 0] = qf[j_near] - gap
        vel_out = vel
    if moving == "goal" and near and cls in URDFS:
        vf[j_near] = 0.0  # arriving fast at a limit it cannot brake before is not a task
    if cls in URDFS:
        lim = None
    else:
        probe = pipeline.load(_doc(cls, index, {"model": "chain", "chain": robot["chain"],
                                                "params": robot.get("params", {}), "torque_limits": [1e6] * n},
                                   q0, qf, None, None))
        path = [q0 + s * (qf - q0) for s in np.linspace(0, 1, 41)]
        hold = np.max([np.abs(probe.robot.G(q)) for q in path], axis=0)
        floor = max(0.2, 0.05 * float(np.max(hold)))  # a joint that holds nothing (a vertical axis)
        tight = moving == "rest"  # a moving boundary with 0.2 % to spare might not brake in time
        lim = [round(float(max(h, floor) * (_margin(rng) if tight else rng.uniform(1.5, 5.0))), 4) for h in hold]
        robot["torque_limits"] = lim
    if vel_out is not None:
        robot["velocity_limits"] = [round(float(v), 4) for v in vel_out]
    if pos_out is not None:
        robot["position_limits"] = [[round(float(lo), 6), round(float(hi), 6)] for lo, hi in pos_out]
    return _doc(cls, index, robot, q0, qf, v0, vf, optimal={} if limited else {"state_limits": False})


def _doc(cls, index, robot, q0, qf, v0, vf, optimal: dict | None = None) -> dict:
    r = lambda v: [round(float(x), 6) for x in np.atleast_1d(v)]  # noqa: E731
    n = len(np.atleast_1d(q0))
    v0 = np.zeros(n) if v0 is None else v0
    vf = np.zeros(n) if vf is None else vf
    return {"title": f"corpus {cls} #{index}", "source": "benchmarks/corpus.py (seeded draw)", "robot": robot,
            "task": {"start": {"q": r(q0), "qd": r(v0)}, "goal": {"q": r(qf), "qd": r(vf)}},
            "stages": {"optimal": dict(optimal or {})}}


def within_state_limits(task: dict) -> bool:
    """Does the optimal stage plan this task within velocity / position limits?"""
    doc = task["doc"]
    if doc["stages"]["optimal"].get("state_limits", True) is False:
        return False
    return doc["robot"]["model"] == "urdf" or "velocity_limits" in doc["robot"] or "position_limits" in doc["robot"]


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
MAX_ITER = {"small": 3000, "large": 1000}  # IPOPT iterations per rockit solve: up to 3 joints, 6-7 joints
RETRY_T0 = 2.0  # up to 3 joints, a failed solve is tried once more from this multiple of the first T0


def reference(task: dict) -> dict:
    """rockit's T on N = 100 and 200 within the task's limits (torques; velocities and positions at
    the nodes where the task plans within them), IPOPT bounded by iterations only (``MAX_ITER``):
    a solve that does not converge leaves the task without a reference, with the reason."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import rockit_ocp

    import pipeline

    try:
        p = pipeline.load(task["doc"])
    except pipeline.InputError as exc:  # e.g. a limit below the holding torque of a pose on the way
        return {"id": task["id"], "method": "rockit", "error": str(exc).splitlines()[0][:200]}
    limited = within_state_limits(task)
    vel = p.velocity_limits if limited else None
    pos = p.position_limits if limited else None
    max_iter = MAX_ITER["small" if p.robot.nq <= 3 else "large"]
    from pipeline.optimal.direct import time_estimate

    T0 = 1.3 * time_estimate(p.robot, p.x0, p.xf, p.limits)  # rockit_ocp's documented guess
    Ts, why, peak, retried = {}, [], None, []
    for N in (100, 200):
        guesses = (T0, RETRY_T0 * T0) if p.robot.nq <= 3 else (T0,)  # 6-7 joints: minutes per solve
        for k, guess in enumerate(guesses):
            r = rockit_ocp.solve(p.robot, p.x0, p.xf, p.limits, N=N, T0=guess,
                                 ipopt_options={"ipopt.max_iter": max_iter}, velocity_limits=vel,
                                 position_limits=pos)
            if r["success"]:
                retried += [f"N={N}"] if k else []
                break
            why.append(f"N={N}{' (T0 x %g)' % RETRY_T0 if k else ''}: {r['status']} after {r['iterations']} iterations")
        Ts[N] = r["T"] if r["success"] else None
        if not r["success"] and p.robot.nq > 3:  # the finer grid costs minutes more, no reference without this
            Ts[200] = None
            why.append("N=200 not tried")
            break
        if r["success"] and vel is not None:
            peak = r["peak_speed_ratio"]
    limits = "torque" + (", velocity and position limits at the nodes" if limited else " limits only")
    out = {"id": task["id"], "method": f"rockit MultipleShooting RK4 M=2, N=100 and N=200, IPOPT max_iter "
                                       f"{max_iter}; {limits}",
           "T_100": Ts[100], "T_200": Ts[200]}
    if retried:  # the first guess failed there; the reference is the solve from the second
        out["method"] += f"; {', '.join(retried)} from the second guess T0 x {RETRY_T0:g}"
    if peak is not None:
        out["peak_speed_ratio_200"] = peak  # |qd| / limit between rockit's nodes (imposed at the nodes)
    if Ts[100] is not None and Ts[200] is not None:
        out["T_ref"], out["T_ref_error"] = Ts[200], abs(Ts[100] - Ts[200])
    else:
        out["error"] = "; ".join(why)
    return out


GOAL_ATOL = 1e-4  # |x(T) - x_f|_inf a plan may miss the goal by and still count as reaching it
LIMIT_RTOL = 1e-6  # relative excess of a limit on the plan's samples still counted as within it


def plan_within_limits(p, traj, limited: bool) -> tuple[bool, float]:
    """(every limit holds on the plan's samples, the end-state miss max(|x(T) - x_f|_inf, |x(0) - x_0|_inf)): torques always;
    velocities and positions where the task plans within them."""
    from pipeline.sim.trajectory import peak_abs_torque

    ok = bool(np.all(peak_abs_torque(traj) <= p.limits * (1 + LIMIT_RTOL)))
    if limited and p.velocity_limits is not None:
        ok &= bool(np.all(np.abs(traj.qd) <= p.velocity_limits * (1 + LIMIT_RTOL)))
    if limited and p.position_limits is not None:
        tol = LIMIT_RTOL * (p.position_limits[:, 1] - p.position_limits[:, 0])
        ok &= bool(np.all((traj.q >= p.position_limits[:, 0] - tol) & (traj.q <= p.position_limits[:, 1] + tol)))
    q, qd = traj.final()
    start = np.concatenate([traj.q[0], traj.qd[0]])  # a re-timed plan could leave another start
    return ok, float(max(np.max(np.abs(np.concatenate([q, qd]) - p.xf)), np.max(np.abs(start - p.x0))))


MESSAGE_CHARS = 2000  # of the stage's message kept per corpus row (corpus.md shows the first 140)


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
    assert st is not None  # the optimal stage was asked for
    out = {"id": task["id"], "class": task["class"], "status": st.status, "stage_s": wall,
           # 2000 characters: the pulse and fallback notes come before the interior-arc lists (at 300
           # the fallback's reason was cut off: corpus panda-001)
           "message": st.message[:MESSAGE_CHARS], "feasible_plan": False}
    if getattr(st, "traceback", None):  # an internal error: where (corpus planar_2r-021 failed so in a dask worker only)
        out["traceback"] = st.traceback.strip().splitlines()[-12:]
    plan = getattr(st, "plan", None)
    if plan is not None and st.status != "failed":
        within, miss = plan_within_limits(p, plan.trajectory, within_state_limits(task))
        out.update(T=float(plan.T), certified=bool(plan.verdict is not None and plan.verdict.verified),
                   within_limits=within, goal_miss=miss, feasible_plan=within and miss <= GOAL_ATOL,
                   gap_estimate=st.summary.get("T_gap_estimate"))  # s: how far above T* an unverified T may be
    return out


@contextlib.contextmanager
def dask_client(workers: int, scheduler: str | None = None):
    """A client of the dask cluster at ``scheduler`` (an address such as tcp://host:8786 or a scheduler
    file, as ``pipeline sweep --scheduler``; its workers need this checkout at the same path), else of a
    LocalCluster of ``workers`` single-threaded processes on 127.0.0.1, stopped on exit."""
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        client = Client(scheduler_file=scheduler) if os.path.isfile(scheduler) else Client(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:
        yield client


def on_dask(fn, tasks: list[dict], workers: int, label: str, scheduler: str | None = None,
            on_result=None) -> list[dict]:
    """``fn`` over ``tasks`` (submitted in this order, first ones first) with a progress bar;
    ``on_result(row)`` is called as each task finishes (the references are stored there)."""
    from dask.distributed import as_completed
    from tqdm import tqdm

    with dask_client(workers, scheduler) as client:
        futures = [client.submit(fn, t, pure=False, priority=len(tasks) - i) for i, t in enumerate(tasks)]
        out = []
        for f in tqdm(as_completed(futures), total=len(futures), desc=label, unit="task"):
            row = f.result()
            out.append(row)
            if on_result is not None:
                on_result(row)
    return sorted(out, key=lambda r: r["id"])


def load_refs(path: Path) -> dict[str, dict]:
    return {r["id"]: r for r in json.loads(path.read_text())["references"]} if path.exists() else {}


def write_refs(path: Path, seed: int, refs: dict[str, dict]) -> None:
    _write_atomic(path, {"seed": seed, "references": sorted(refs.values(), key=lambda r: r["id"])})


def _write_atomic(path: Path, doc: dict) -> None:
    """JSON, atomically (a stopped job leaves the previous complete file)."""
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1, default=_plain) + "\n")
    os.replace(tmp, path)


def partial_path(out: Path, seed: int) -> Path:
    """Where ``run`` stores each measured row as it ends (git-ignored: results/.*), deleted when
    the run has written its results."""
    return out / f".corpus_partial_seed{seed}.json"


def resumed_rows(path: Path, seed: int, commit: str, ids: set[str]) -> dict[str, dict]:
    """The rows of a stopped ``run`` worth keeping: same seed, measured at this same commit (not one
    with uncommitted changes: the code may differ), of the tasks asked for now."""
    if not path.exists() or commit.endswith("+changes"):
        return {}
    old = json.loads(path.read_text())
    if old.get("seed") != seed or old.get("commit") != commit:
        return {}
    return {r["id"]: r for r in old["rows"] if r["id"] in ids}


def run_references(tasks: list[dict], path: Path, seed: int, *, workers: int = 1,
                   scheduler: str | None = None, retry_failed: bool = False) -> dict[str, dict]:
    """The references of the tasks not yet stored in ``path`` (``retry_failed``: and of those stored
    without one), cheapest classes first (in a class, the tasks of the test slice's kind first), the
    file rewritten after every finished task: a stopped run resumes where it stopped."""
    refs = load_refs(path)
    todo = sorted((t for t in tasks if t["id"] not in refs or (retry_failed and "T_ref" not in refs[t["id"]])),
                  key=lambda t: (COST.index(t["class"]), not _slice_kind(t), t["id"]))  # the slice's kind first

    def store(row: dict) -> None:
        refs[row["id"]] = row
        write_refs(path, seed, refs)

    if todo:
        on_dask(reference, todo, workers, "references", scheduler, on_result=store)
    return refs


# ---- the test slice (issue 30, item 7) ---------------------------------------------------------
# tasks per class: mostly closed-form, a few 2R / PR arms and 3R chains (of the kind ``_slice_kind``)
SLICE_QUOTA = {"pendulum": 5, "inverted_pendulum": 5, "mass_spring_damper": 5, "planar_2r": 6, "planar_pr": 6,
               "chain_3r": 3}
SLICE_SEED = 7


def _slice_kind(task: dict) -> bool:
    """A task of the kind the slice holds: any 1-DOF task; of 2-3 joints, rest to rest, no joint
    turned beyond a full turn and (3R) torque-only; the others cost the stage up to minutes today."""
    if task["class"] in ("pendulum", "inverted_pendulum", "mass_spring_damper"):
        return True
    t = task["doc"]["task"]
    rest = not any(t["start"]["qd"]) and not any(t["goal"]["qd"])
    turn = np.max(np.abs(np.subtract(t["goal"]["q"], t["start"]["q"]))) > 2 * np.pi
    return rest and not turn and not within_state_limits(task)


def slice_tasks(tasks: list[dict], refs: dict[str, dict]) -> list[dict]:
    """About 30 tasks for the test suite, by a seeded rule (not picked by outcome): per class of
    ``SLICE_QUOTA``, the first tasks with a stored reference in a seeded permutation of the class's
    tasks of the slice's kind (``_slice_kind``); more references stored later change the slice only
    where a task before the last one picked gains one."""
    out = []
    for k, (cls, count) in enumerate(SLICE_QUOTA.items()):
        of = sorted((t for t in tasks if t["class"] == cls and _slice_kind(t)), key=lambda t: t["id"])
        order = np.random.default_rng([SLICE_SEED, k]).permutation(len(of))  # fixed by the seed alone
        picked = [of[i] for i in order if refs.get(of[i]["id"], {}).get("T_ref")][:count]
        out += sorted(picked, key=lambda t: t["id"])
    return out


# ---- the summary ----------------------------------------------------------------------------------
TIMING_POINTER = "wall times change with the machine: corpus_timing.json beside this file (not committed)"


def excess(row: dict, ref: dict) -> float | None:
    """(T - T_ref) / T_ref, or None without a plan or a reference."""
    return (row["T"] - ref["T_ref"]) / ref["T_ref"] if row.get("T") is not None and ref.get("T_ref") else None


def summarize(rows: list[dict], refs: dict[str, dict]) -> tuple[dict, dict, dict]:
    """Per class: the issue's keys (fractions 0..1 of the class's tasks, T excess over the tasks with
    a reference; stage_s_* None here, see TIMING_POINTER); the reference counts apart; and the
    stage's wall-time median and p95 (not committed: they change with the machine)."""
    classes, counts, timing = {}, {}, {}
    for cls in CLASSES:
        rs = [r for r in rows if r["class"] == cls]
        if not rs:
            continue
        ex, below, covers = [], 0, []
        for r in rs:
            ref = refs.get(r["id"], {})
            e = excess(r, ref)
            if e is not None:
                ex.append(e)
                below += e < -(ref["T_ref_error"] / ref["T_ref"]) - 1e-9
                if not r.get("certified") and r.get("gap_estimate") is not None:  # target 3c's second half
                    covers.append(r["T"] - ref["T_ref"] <= r["gap_estimate"] + ref["T_ref_error"])
        s = np.array([r["stage_s"] for r in rs if "stage_s" in r])
        frac = lambda k: sum(bool(r.get(k)) for r in rs) / len(rs)  # noqa: E731
        classes[cls] = {
            "tasks": len(rs), "feasible_plan": frac("feasible_plan"),
            "status_ok": sum(r["status"] == "ok" for r in rs) / len(rs), "certified": frac("certified"),
            "T_excess_median": float(np.median(ex)) if ex else None,
            "T_excess_p95": float(np.percentile(ex, 95)) if ex else None,
            "T_excess_max": float(np.max(ex)) if ex else None,
            "stage_s_median": None, "stage_s_p95": None,
            # uncertified tasks with a reference and a stated gap estimate: the share where T - T_ref <= estimate + ref error
            "gap_estimate_covers": float(np.mean(covers)) if covers else None}
        counts[cls] = {"with_reference": len(ex), "T_below_reference": below, "gap_estimated": len(covers),
                       "within_state_limits": sum(bool(r.get("state_limited")) for r in rs)}
        timing[cls] = {"stage_s_median": float(np.median(s)) if len(s) else None,
                       "stage_s_p95": float(np.percentile(s, 95)) if len(s) else None}
    return classes, counts, timing


def figure(rows: list[dict], refs: dict[str, dict], path: Path) -> None:
    """T excess per class, one dot per task with a reference (symmetric-log axis: 1e-6 to 1e-1
    side by side), certified and not marked apart."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams["svg.hashsalt"] = "corpus"  # the SVG's element ids: the same file from the same data
    names = [c for c in CLASSES if any(r["class"] == c for r in rows)]
    fig, ax = plt.subplots(figsize=(8, 4.2))
    rng = np.random.default_rng(0)  # the horizontal jitter only
    labelled, every = set(), []
    for k, cls in enumerate(names):
        for cert, style in ((True, dict(marker="o", color="tab:green")), (False, dict(marker="x", color="tab:red"))):
            e = [excess(r, refs.get(r["id"], {})) for r in rows if r["class"] == cls and bool(r.get("certified")) == cert]
            e = [v for v in e if v is not None]
            if e:
                label = None if cert in labelled else ("certified" if cert else "not certified")
                labelled.add(cert)
                ax.scatter(k + rng.uniform(-0.2, 0.2, len(e)), e, s=14, alpha=0.7, lw=0.8, label=label, **style)
                every += e
    ax.axhline(0.0, color="k", lw=0.6)
    ax.axhline(0.005, color="tab:red", lw=0.6, ls="--", label="+0.5 % (issue 30, target c)")
    ax.set_yscale("symlog", linthresh=1e-6)
    top = max([abs(v) for v in every] + [0.01])
    ax.set_ylim(-2 * top, 2 * top)
    ax.set_xticks(range(len(names)), names, rotation=30, ha="right")
    ax.set_ylabel("(T - T_ref) / T_ref")
    ax.set_title("The optimal stage's T over the rockit reference, per task")
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, metadata={"Date": None})  # no timestamp: the file changes only with the data
    plt.close(fig)


def markdown(summary: dict, counts: dict, rows: list[dict], meta: dict) -> str:
    pct = lambda v: "-" if v is None else f"{100 * v:.1f} %"  # noqa: E731
    ex = lambda v: "-" if v is None else f"{100 * v:+.3f} %"  # noqa: E731
    lines = ["# The optimal stage on a seeded task corpus", "",
             f"Generated by `python benchmarks/corpus.py run` (seed {meta['seed']}, the tasks of each class in the "
             f"table; references: rockit, the method stored per "
             f"task in benchmarks/corpus_references_seed{meta['seed']}.json; a task without one is listed with the reason). T excess = (T - T_ref) / T_ref "
             "over the tasks with a reference; 'below ref': tasks whose T is below the reference by more than "
             "the reference's own error (rockit found a worse local optimum, or, within velocity limits, "
             "rockit holds them at its nodes only). Feasible plan: every limit holds on the plan's samples "
             f"(relative {LIMIT_RTOL:g}) and it leaves the start and reaches the goal within {GOAL_ATOL:g}. The stage's wall times "
             "are in corpus_timing.json beside this file, not committed (committed results change only when "
             "the answers do). Measured at commit " + ", ".join(sorted({str(r.get("commit", "unrecorded")) for r in rows}))
             + " (per task in corpus.json: `run --merge` keeps the other classes' rows of an earlier run).", "",
             "![T excess per class](corpus.svg)", "",
             "The gap estimate (target 3c): over the uncertified tasks with a reference whose stage stated "
             "`T_gap_estimate` (torque limits only), the share where T - T_ref <= the estimate + the reference's error.", "",
             "| class | tasks | within state limits | feasible plan | status ok | certified | with ref | below ref | "
             "T excess median | p95 | max | gap estimate covers |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for cls, c in summary.items():
        n = counts[cls]
        lines.append(f"| {cls} | {c['tasks']} | {n['within_state_limits']} | {pct(c['feasible_plan'])} | "
                     f"{pct(c['status_ok'])} | {pct(c['certified'])} | {n['with_reference']} | "
                     f"{n['T_below_reference']} | {ex(c['T_excess_median'])} | {ex(c['T_excess_p95'])} | "
                     f"{ex(c['T_excess_max'])} | {pct(c['gap_estimate_covers'])} of {n['gap_estimated']} |")
    lines += ["", "## Every task", "",
              "| task | status | certified | feasible | T [s] | T_ref [s] | ref error [s] | message / no reference |",
              "|---|---|---|---|---:|---:|---:|---|"]
    for r in rows:
        ref = meta["refs"].get(r["id"], {})
        t = "-" if r.get("T") is None else f"{r['T']:.8f}"
        tr = "-" if ref.get("T_ref") is None else f"{ref['T_ref']:.8f}"
        te = "-" if ref.get("T_ref_error") is None else f"{ref['T_ref_error']:.1e}"
        why = "" if ref.get("T_ref") else f" (no reference: {ref.get('error', 'not computed')[:80]})"
        msg = (r["message"][:140] + why).replace("|", "/").replace("\n", " ") or "-"
        lines.append(f"| {r['id']} | {r['status']} | {r.get('certified', '-')} | {r.get('feasible_plan', '-')} | "
                     f"{t} | {tr} | {te} | {msg} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("step", choices=["references", "run"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--per-class", type=int, default=40, help="tasks per closed-form class")
    ap.add_argument("--arm-tasks", type=int, default=25, help="tasks per arm class (3R, 7R chain, UR5, Panda)")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    ap.add_argument("--scheduler", default=None, help="address or scheduler file of an existing dask cluster")
    ap.add_argument("--classes", nargs="+", choices=CLASSES, default=None, help="only these classes")
    ap.add_argument("--refs", type=Path, default=None, help="references file (default: per seed, benchmarks/)")
    ap.add_argument("--retry-failed", action="store_true", help="references: recompute stored tasks without one")
    ap.add_argument("--out", type=Path, default=ROOT / "results")
    ap.add_argument("--merge", action="store_true",
                    help="run: keep the other classes' rows of the existing corpus.json (and their stage times)")
    a = ap.parse_args(argv)
    tasks = corpus(a.seed, a.per_class, a.arm_tasks)
    if a.classes:
        tasks = [t for t in tasks if t["class"] in a.classes]
    if a.step == "references":
        refs_file = a.refs or refs_path(a.seed)
        done = run_references(tasks, refs_file, a.seed, workers=a.workers, scheduler=a.scheduler,
                              retry_failed=a.retry_failed)
        print(f"{sum('T_ref' in r for r in done.values())} of {len(done)} stored tasks have a reference -> {refs_file}")
        return 0
    refs = load_refs(a.refs or refs_path(a.seed))
    commit = _commit()  # what measures them (read before: a commit made meanwhile did not)
    if a.merge:  # a file that cannot be merged stops the run before it measures anything
        kept_rows(a.out, a.seed, set())
    rows = measure_all(tasks, a.out, a.seed, commit, a.workers, a.scheduler)
    if a.merge:
        rows = sorted(kept_rows(a.out, a.seed, {t["class"] for t in tasks}) + rows,
                      key=lambda r: (CLASSES.index(r["class"]), r["id"]))
    summary, counts, timing = summarize(rows, refs)
    meta = {"seed": a.seed, "per_class": a.per_class, "arm_tasks": a.arm_tasks,
            "tasks_per_class": {c: sum(r["class"] == c for r in rows) for c in CLASSES if any(r["class"] == c for r in rows)},
            "references": f"benchmarks/corpus_references_seed{a.seed}.json",
            "with_reference": sum(bool(refs.get(r["id"], {}).get("T_ref")) for r in rows),
            "stage_s": TIMING_POINTER}
    a.out.mkdir(parents=True, exist_ok=True)
    machine = f"{platform.machine()}, {_cores()} usable cores"
    (a.out / "corpus_timing.json").write_text(json.dumps({"machine": machine, "classes": timing,
                                                          "tasks": {r["id"]: r.get("stage_s") for r in rows}},
                                                         indent=1) + "\n")
    for r in rows:  # committed results carry no wall time
        r.pop("stage_s", None)
    (a.out / "corpus.json").write_text(json.dumps({**meta, "classes": summary, "reference_counts": counts,
                                                  "tasks": rows}, indent=1, default=_plain) + "\n")
    figure(rows, refs, a.out / "corpus.svg")
    text = markdown(summary, counts, rows, {**meta, "refs": refs})
    (a.out / "corpus.md").write_text(text)
    partial_path(a.out, a.seed).unlink(missing_ok=True)  # written: nothing left to resume
    print(text)
    return 0


def measure_all(tasks: list[dict], out: Path, seed: int, commit: str, workers: int,
                scheduler: str | None = None) -> list[dict]:
    """:func:`measure` over the tasks on dask, each row stored as it ends (:func:`partial_path`): a
    stopped run (the arm classes take hours) resumes from the rows measured at the same commit."""
    path = partial_path(out, seed)
    done = resumed_rows(path, seed, commit, {t["id"] for t in tasks})
    if done:
        print(f"resuming: {len(done)} of {len(tasks)} tasks measured at {commit} kept from {path}")
    out.mkdir(parents=True, exist_ok=True)
    limited = {t["id"]: within_state_limits(t) for t in tasks}

    def store(row: dict) -> None:
        row["state_limited"] = limited[row["id"]]
        row["commit"] = commit  # a merged file holds rows of earlier runs too
        done[row["id"]] = row
        _write_atomic(path, {"seed": seed, "commit": commit, "rows": list(done.values())})

    todo = [t for t in tasks if t["id"] not in done]
    if todo:
        on_dask(measure, todo, workers, "optimal stage", scheduler, on_result=store)
    return sorted(done.values(), key=lambda r: r["id"])


def kept_rows(out: Path, seed: int, measured: set[str]) -> list[dict]:
    """``run --merge``: the rows of the classes not measured now, from the existing corpus.json of
    the same seed (with their stage times from corpus_timing.json), each with the commit that
    measured it."""
    path = out / "corpus.json"
    if not path.exists():
        return []
    old = json.loads(path.read_text())
    if old.get("seed") != seed:
        raise SystemExit(f"{path}: seed {old.get('seed')}, not {seed}: nothing to merge")
    timing = out / "corpus_timing.json"
    walls = json.loads(timing.read_text()).get("tasks", {}) if timing.exists() else {}
    rows = [r for r in old["tasks"] if r["class"] not in measured]
    for r in rows:
        if walls.get(r["id"]) is not None:
            r["stage_s"] = walls[r["id"]]
    return rows


def _commit() -> str:
    """The checkout's commit, '+changes' if pipeline/ or configs/ (what computes the answers) differ from it; read only."""
    import subprocess

    def git(*args: str) -> str:
        return subprocess.run(["git", "--no-optional-locks", *args], cwd=ROOT, capture_output=True, text=True).stdout.strip()

    head = git("rev-parse", "--short", "HEAD") or "unknown"
    return head + ("+changes" if git("status", "--porcelain", "--", "pipeline", "configs") else "")


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _plain(v):
    return None if isinstance(v, float) and not math.isfinite(v) else float(v)


if __name__ == "__main__":
    sys.exit(main())
