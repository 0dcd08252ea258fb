"""Benchmarks of the pipeline against independent references, rockit, toppra, and itself.

    python benchmarks/run.py            # everything; writes results/benchmarks.md
    python benchmarks/run.py --quick    # fewer repeats and grid sizes (a smoke run)

A full run took 4839 s (about 81 min) for the committed results/benchmarks.md (2026-12-25, 2 cores,
AMD EPYC), most of it the real arms of section 6 (rockit on the UR5 and the Panda, and the finer
grids of benchmarks/fine_grid.py); ``--sections`` runs a subset.

Sections (benchmarks/README.md explains every table):

1. exercises 06-09 (torque-limited, time-optimal): our T* and switch instants against the
   independent scipy references of tests/reference; our wall time per stage; rockit's naive
   direct method (N = 100, 400) and TOPP-RA (100, 1000 grid points), measured in the same run;
2. the whole ``pipeline run problems/exercise_08.yaml`` process against one naive rockit solve;
3. scaling of the optimal stage with the grid size N and with the number of joints (1, 2, 3R
   planar, 6R spatial from benchmarks/robots.py), with a breakdown of where its time goes;
4. the cost of one closed-loop simulation (scipy + Python RHS, scipy + compiled CasADi RHS,
   CasADi integrator) at rtol 1e-10;
5. a cProfile of the optimal stage on exercise 8;
6. stand-alone scripts run in fresh processes: one QP step of law qp (qp_step.py), a 1 s closed
   loop of a 6-joint arm at 1 kHz (closed_loop_6dof.py), a 10^4-sample sweep (sweep.py), and the
   UR5 and the Panda against rockit, TOPP-RA and ruckig, within their velocity limits too
   (real_arms.py, fine_grid.py).

Nothing is written except results/benchmarks.md (pipeline runs write into a temporary folder
that is deleted). rockit is imported only here (``pip install rockit-meco``).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))  # tests.reference (independent solutions, numpy/scipy only)

import robots  # noqa: E402  (benchmarks/robots.py)
from timing import PART_ORDER, breakdown, loadavg, machine, say, timed, timed_subprocess  # noqa: E402

EXERCISES = ("exercise_06", "exercise_07", "exercise_08", "exercise_09")
REFERENCE_MODULE = {"exercise_06": "one_link", "exercise_07": "mass_spring", "exercise_08": "planar_2r",
                    "exercise_09": "planar_pr"}
OUT = ROOT / "results" / "benchmarks.md"


# ---- formatting ------------------------------------------------------------------------------------
def f_s(v, nd=3) -> str:
    """Seconds with ``nd`` significant digits, '-' for missing."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{nd}g}" if v < 1000 else f"{v:.0f}"


def f_e(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.1e}"


def f_T(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.10f}"


def f_x(v) -> str:
    """A ratio."""
    if v is None or not math.isfinite(v):
        return "-"
    return f"{v:.2f}x" if v < 100 else f"{v:.0f}x"


def table(head, rows) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


# ---- references -------------------------------------------------------------------------------------
def reference(pid: str) -> dict:
    """T_star and per-joint switch instants from tests/reference (timed: it is a solver too)."""
    import importlib

    mod = importlib.import_module(f"tests.reference.{REFERENCE_MODULE[pid]}")
    t0 = time.perf_counter()
    r = mod.time_optimal()
    wall = time.perf_counter() - t0
    sw = [r["switch_times"]] if "switch_times" in r else [r[k] for k in sorted(r) if k.startswith("switch_times_q")]
    return {"T": float(r["T_star"]), "switches": [list(map(float, s)) for s in sw], "wall": wall, "module": mod}


def our_switches(answers: dict, n: int) -> list[list[float]]:
    if n == 1:
        return [list(answers.get("switch_times", []))]
    return [list(answers.get(f"switch_times_q{i + 1}", [])) for i in range(n)]


def switch_error(ours, ref) -> float | str:
    if [len(a) for a in ours] != [len(b) for b in ref]:
        return f"structure differs ({[len(a) for a in ours]} vs {[len(b) for b in ref]} switches)"
    d = [abs(a - b) for A, B in zip(ours, ref) for a, b in zip(A, B)]
    return max(d) if d else 0.0


def with_grid(config, **optimal_changes):
    """The config with some ``optimal`` settings changed (pydantic frozen models)."""
    return config.model_copy(update={"optimal": config.optimal.model_copy(update=optimal_changes)})


# ---- section 1: exercises ---------------------------------------------------------------------------
def bench_exercises(args, report: dict):
    import rockit_ocp

    from pipeline.loading import load_problem
    from pipeline.optimal.baselines import toppra_along, toppra_straight
    from pipeline.runner import run_problem

    t0 = time.perf_counter()
    import rockit  # noqa: F401  (import cost measured once, excluded from the solve times)
    report["rockit_import_s"] = time.perf_counter() - t0

    rows = []
    for pid in EXERCISES:
        say(f"[exercises] {pid}")
        prob = load_problem(ROOT / "problems" / f"{pid}.yaml")
        n = prob.robot.nq
        ref = reference(pid)
        runs, tm = [], None
        for _ in range(args.repeat):
            r_, t_ = timed(lambda: run_problem(prob))
            runs.append(r_)
            tm = t_ if tm is None else type(t_)(tm.wall + t_.wall, tm.cpu + t_.cpu)
        # the optimal stage alone, warm (after imports and a first run), forked and serial
        # multi-start, in a fresh process that holds only what `pipeline run` would (this one
        # also holds rockit and every earlier result, which makes each fork dearer)
        stage_alone = {}
        for w in ("auto", 1):
            cmd = [sys.executable, str(HERE / "run.py"), "--stage-timing", str(ROOT / "problems" / f"{pid}.yaml"),
                   "--workers", str(w), "--repeat-stage", str(args.stage_repeat)]
            proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
            try:
                stage_alone[str(w)] = json.loads(proc.stdout.strip().splitlines()[-1])
            except (ValueError, IndexError):
                say(f"    stage timing failed: {proc.stderr.strip()[-300:]}")
        run_ = runs[-1]
        stage_walls = {name: float(np.median([r.stages[name].wall_time for r in runs])) for name in run_.stages}
        opt = run_.stages["optimal"]
        T = float(opt.answers.get("T_star", float("nan")))
        sw = switch_error(our_switches(opt.answers, n), ref["switches"])
        row = {"pid": pid, "n": n, "T_ref": ref["T"], "ref_wall": ref["wall"], "T": T, "err": abs(T - ref["T"]),
               "switch_err": sw, "method": opt.summary.get("method"), "stages": stage_walls,
               "total": tm.median, "total_cpu": tm.cpu_median, "status": "ok" if run_.ok else "failed",
               "stage_alone": stage_alone}
        # rockit, same problem, same run
        for N in (100, 400):
            rep = args.rockit_repeat if N == 100 else 1
            res, t = timed(lambda: rockit_ocp.solve(prob.robot, prob.x0, prob.xf, prob.limits, N=N, M=2), repeat=rep)
            row[f"rockit{N}"] = {"T": res["T"], "err": abs(res["T"] - ref["T"]), "wall": t.median, "cpu": t.cpu_median,
                                 "iters": res["iterations"], "status": res["status"], "repeat": rep}
            say(f"    rockit N={N}: T={res['T']:.10f} err={abs(res['T'] - ref['T']):.2e} wall={t.median:.2f} s "
                f"({res['status']}, {res['iterations']} it)")
        # the same N = 100 with a tight IPOPT tolerance: separates the grid's error from IPOPT's
        res = rockit_ocp.solve(prob.robot, prob.x0, prob.xf, prob.limits, N=100, M=2,
                               ipopt_options={"ipopt.tol": 1e-12})
        row["rockit100_tight"] = {"T": res["T"], "err": abs(res["T"] - ref["T"]), "wall": res["wall_time_s"],
                                  "status": res["status"]}
        # toppra: straight joint path (a different, path-constrained problem) and the optimum's path
        plan = opt.trajectories.get("plan")
        for G in (100, 1000):
            b = toppra_straight(prob.robot, prob.q0, prob.qf, prob.limits, gridpoints=G)
            a = toppra_along(prob.robot, plan, prob.limits, gridpoints=G)
            row[f"toppra{G}"] = {"straight_T": b.T, "straight_wall": b.wall_time, "straight_ok": b.ok,
                                 "straight_feasible": b.feasible, "along_T": a.T, "along_wall": a.wall_time,
                                 "along_err": abs(a.T - ref["T"]) if a.ok else float("nan")}
        say(f"    ours: T={T:.13f} err={row['err']:.1e} optimal {stage_walls.get('optimal', 0):.2f} s, "
            f"run {tm.median:.2f} s")
        rows.append(row)
    report["exercises"] = rows


def render_exercises(report) -> str:
    rows = report["exercises"]
    out = ["## 1. Exercises 06-09: accuracy and wall time, ours vs rockit vs TOPP-RA", ""]
    out.append("### 1a. Minimum time T against the independent reference")
    out.append("")
    out.append("Errors are |T - T_ref| in seconds; T_ref from `tests/reference` (scipy shooting on the "
               "switching times, DOP853 rtol 1e-12). rockit: `FreeTime`, `MultipleShooting(N, M=2, intg='rk')`, "
               "IPOPT defaults. TOPP-RA along the optimum's own path should reproduce T_ref (its error is a "
               "discretisation error of TOPP-RA); p is the observed order of rockit's error, "
               "log(err100/err400)/log 4. The column with IPOPT tol 1e-12 (instead of the default 1e-8) shows how "
               "much of rockit's error is IPOPT's stopping tolerance (an interior point keeps the controls "
               "slightly off their bounds) rather than the grid.")
    out.append("")
    head = ["exercise", "n", "T_ref [s]", "ours T [s]", "ours err", "ours switch err [s]", "rockit N=100 err",
            "rockit N=400 err", "p", "rockit N=100, IPOPT tol 1e-12, err", "TOPP-RA along, 100 / 1000 err"]
    body = []
    for r in rows:
        e1, e4 = r["rockit100"]["err"], r["rockit400"]["err"]
        p = math.log(e1 / e4) / math.log(4) if e1 > 0 and e4 > 0 else float("nan")
        sw = r["switch_err"] if isinstance(r["switch_err"], str) else f_e(r["switch_err"])
        body.append([r["pid"], r["n"], f_T(r["T_ref"]), f_T(r["T"]), f_e(r["err"]), sw, f_e(e1), f_e(e4),
                     f"{p:.2f}" if math.isfinite(p) else "-", f_e(r["rockit100_tight"]["err"]),
                     f"{f_e(r['toppra100']['along_err'])} / {f_e(r['toppra1000']['along_err'])}"])
    out += [table(head, body), ""]

    out.append("### 1b. Wall times [s], same run")
    out.append("")
    out.append(f"Ours: median of {report['args']['repeat']} in-process `run_problem` calls "
               "(every stage of the problem file, no report rendering; the baselines stage runs in a forked "
               "process beside replay and track, so 'all stages' is less than the sum of the columns). "
               f"'optimal alone' is `stages.optimal.run` called {report['args']['stage_repeat']} times after a "
               "warm-up run (imports done, IPOPT loaded), in a fresh process (`run.py --stage-timing`): median "
               "(best), with the multi-start solves on the usable cores (workers auto) and serially (workers 1). rockit: construction + transcription + "
               f"solve, median of {report['args']['rockit_repeat']} (N=100) / 1 (N=400); its import "
               f"({report['rockit_import_s']:.2f} s) is excluded. Ratios > 1 mean rockit is slower than our "
               "whole optimal stage (multi-start + refinement + PMP check + plan + cubic).")
    out.append("")
    head = ["exercise", "optimal", "optimal alone, workers auto", "optimal alone, serial", "baselines (forked)",
            "replay", "track", "all stages", "rockit N=100", "rockit N=400", "rockit100 / optimal",
            "rockit400 / optimal", "reference solver"]
    body = []
    for r in rows:
        s = r["stages"]
        o = s.get("optimal", float("nan"))
        sa = r.get("stage_alone", {})
        cell = lambda k: f"{f_s(sa[k]['median'])} ({f_s(sa[k]['best'])})" if k in sa else "-"  # noqa: E731
        body.append([r["pid"], f_s(o), cell("auto"), cell("1"), f_s(s.get("baselines")) if "baselines" in s else "-",
                     f_s(s.get("replay")), f_s(s.get("track")), f_s(r["total"]),
                     f_s(r["rockit100"]["wall"]), f_s(r["rockit400"]["wall"]),
                     f_x(r["rockit100"]["wall"] / o), f_x(r["rockit400"]["wall"] / o), f_s(r["ref_wall"])])
    out += [table(head, body), ""]
    out.append("IPOPT iterations of rockit (N=100 / 400): " + ", ".join(
        f"{r['pid']} {r['rockit100']['iters']} / {r['rockit400']['iters']}" for r in rows) + ".")
    out.append("")

    out.append("### 1c. TOPP-RA (toppra 0.6, seidel, interpolation discretisation, JointTorqueConstraint)")
    out.append("")
    out.append("Straight joint-space path q0 -> qf: a path-constrained problem, so T >= T_ref (equal only "
               "for one joint, where the straight path is the only path). Wall time is toppra's (path set-up "
               "+ solve), without the pipeline's dense torque check.")
    out.append("")
    head = ["exercise", "straight T, 100 pts", "wall", "straight T, 1000 pts", "wall", "T(1000) / T_ref",
            "along-optimum T, 1000 pts", "wall"]
    body = []
    for r in rows:
        a, b = r["toppra100"], r["toppra1000"]
        body.append([r["pid"], f_T(a["straight_T"]), f_s(a["straight_wall"]), f_T(b["straight_T"]),
                     f_s(b["straight_wall"]), f"{b['straight_T'] / r['T_ref']:.4f}", f_T(b["along_T"]),
                     f_s(b["along_wall"])])
    out += [table(head, body), ""]
    return "\n".join(out)


# ---- section 2: whole process vs one rockit solve ---------------------------------------------------
def bench_process(args, report: dict):
    say("[process] pipeline run problems/exercise_08.yaml vs rockit N=100")
    env = dict(os.environ, MPLBACKEND="Agg")
    with tempfile.TemporaryDirectory(prefix="bench_out_") as tmp:
        cmd_p = [sys.executable, "-m", "pipeline", "run", "problems/exercise_08.yaml", "--out", tmp, "--no-index", "-q"]
        cmd_r = [sys.executable, str(HERE / "rockit_ocp.py"), "problems/exercise_08.yaml", "--N", "100", "--M", "2"]
        from timing import Timing

        tp, tr = Timing(), Timing()
        rc_p = rc_r = None
        rockit_json = {}
        for _ in range(args.process_repeat):  # interleaved, so a load change hits both
            proc, t = timed_subprocess(cmd_p, cwd=ROOT, env=env)
            tp.wall += t.wall; tp.cpu += t.cpu; rc_p = proc.returncode
            proc, t = timed_subprocess(cmd_r, cwd=ROOT, env=env)
            tr.wall += t.wall; tr.cpu += t.cpu; rc_r = proc.returncode
            try:
                rockit_json = json.loads(proc.stdout.strip().splitlines()[-1])
            except (ValueError, IndexError):
                rockit_json = {"error": proc.stderr[-300:]}
        # where the process's time goes: imports alone, then one run under cProfile
        _, t_imp = timed_subprocess([sys.executable, "-c", IMPORTS], repeat=args.process_repeat, cwd=ROOT, env=env)
        _, t_py = timed_subprocess([sys.executable, "-c", "pass"], repeat=args.process_repeat, cwd=ROOT, env=env)
        prof = Path(tmp) / "cli.prof"
        w0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cProfile", "-o", str(prof)] + cmd_p[1:], cwd=ROOT, env=env,
                       capture_output=True, text=True)
        prof_wall = time.perf_counter() - w0
        parts = _process_parts(prof)
    ex8 = next((r for r in report.get("exercises", []) if r["pid"] == "exercise_08"), None)
    report["process_parts"] = {"interpreter": t_py.median, "imports": t_imp.median, "profiled_wall": prof_wall,
                               "parts": parts}
    report["process"] = {"pipeline": {"wall": tp.wall, "cpu": tp.cpu, "rc": rc_p},
                         "rockit_process": {"wall": tr.wall, "cpu": tr.cpu, "rc": rc_r, "solve": rockit_json},
                         "rockit_inprocess": None if ex8 is None else ex8["rockit100"]}
    say(f"    pipeline process {tp.median:.2f} s (rc {rc_p}); rockit process {tr.median:.2f} s; "
        f"rockit solve incl. setup {rockit_json.get('wall_time_s', float('nan')):.2f} s")


IMPORTS = ("import pipeline.cli, pipeline.loading, pipeline.runner, pipeline.stages.optimal, pipeline.stages.replay, "
           "pipeline.stages.track, pipeline.report.render")
PROCESS_PARTS = (("cli.py", "_run", "pipeline CLI _run (everything after interpreter start + `import pipeline.cli`)"),
                 ("problem.py", "load_problem", "load_problem (validation, robot build)"),
                 ("runner.py", "run_problem", "run_problem (all stages)"),
                 ("optimal.py", "run", "  stage optimal"),
                 ("replay.py", "run", "  stage replay"),
                 ("track.py", "run", "  stage track"),
                 ("runner.py", "write_results", "write_results (summary.json, report)"),
                 ("figures.py", "all_figures", "  figures (matplotlib SVG), incl. importing matplotlib"))


def _process_parts(prof_path) -> list:
    """Cumulative times of PROCESS_PARTS in a cProfile dump (profiler overhead included)."""
    try:
        st = pstats.Stats(str(prof_path))
    except (OSError, TypeError, ValueError):
        return []
    out = []
    for fname, func, label in PROCESS_PARTS:
        cum = sum(v[3] for (f, _, fn), v in st.stats.items() if f.endswith(f"pipeline/{fname}") or
                  f.endswith(f"pipeline/stages/{fname}") or f.endswith(f"pipeline/report/{fname}")
                  if fn == func)
        out.append((label, cum))
    return out


def render_process(report) -> str:
    p = report.get("process")
    if not p:
        return ""
    import statistics as st

    pw, rw = st.median(p["pipeline"]["wall"]), st.median(p["rockit_process"]["wall"])
    pc, rc = st.median(p["pipeline"]["cpu"]), st.median(p["rockit_process"]["cpu"])
    solve = p["rockit_process"]["solve"].get("wall_time_s", float("nan"))
    inproc = p["rockit_inprocess"]["wall"] if p["rockit_inprocess"] else float("nan")
    out = ["## 2. The whole `pipeline run problems/exercise_08.yaml` vs one naive rockit solve", ""]
    out.append(f"Median of {len(p['pipeline']['wall'])} interleaved runs each. The pipeline process is "
               "`python -m pipeline run problems/exercise_08.yaml --out TMP --no-index -q`: interpreter start, "
               "imports, validation, all stages (optimal, baselines, replay, track) and the report (summary.json, "
               "md, html, SVG figures); the baselines stage and the misprint checks run in forked processes "
               "beside replay, track and the figures (so the cProfile parts below, which see the parent only, "
               "do not add up to the wall time). The rockit process is `python benchmarks/rockit_ocp.py problems/exercise_08.yaml "
               "--N 100` (interpreter, imports, problem loading, one solve). 'rockit solve' is the setup + solve "
               "part alone (no interpreter start or imports), inside that process and in section 1.")
    out.append("")
    head = ["what", "wall [s]", "CPU [s]", "rockit / pipeline (wall)", "rockit / pipeline (CPU)"]
    rows = [["pipeline run exercise_08 (process, all stages + report)", f_s(pw), f_s(pc), "1", "1"],
            ["rockit N=100, M=2 (process)", f_s(rw), f_s(rc), f_x(rw / pw), f_x(rc / pc)],
            ["rockit N=100, M=2 (solve incl. setup, in that process)", f_s(solve), "-", f_x(solve / pw), "-"],
            ["rockit N=100, M=2 (solve incl. setup, section 1)", f_s(inproc), "-", f_x(inproc / pw), "-"]]
    out += [table(head, rows), ""]
    pp = report.get("process_parts")
    if pp:
        out.append(f"Where the pipeline process's time goes: bare interpreter start {pp['interpreter']:.3f} s; "
                   f"`python -c \"{IMPORTS}\"` {pp['imports']:.2f} s (median). One more run under cProfile "
                   f"({pp['profiled_wall']:.2f} s wall with the profiler's overhead), cumulative times:")
        out.append("")
        out += [table(["part", "cumulative [s]"], [[lbl, f_s(v)] for lbl, v in pp["parts"]]), ""]
    verdict = "faster" if pw < solve else "slower"
    out.append(f"**The whole pipeline process is {verdict} than a single rockit solve (setup + solve): "
               f"ratio rockit/pipeline = {solve / pw:.2f} (process vs process: {rw / pw:.2f}).** "
               f"Exit codes: pipeline {p['pipeline']['rc']}, rockit {p['rockit_process']['rc']}.")
    out.append("")
    return "\n".join(out)


# ---- section 3: scaling of the optimal stage ---------------------------------------------------------
def stage_profile(problem_path: str, grid: int | None, multistart: int | None = None, log=None) -> dict:
    """Run the optimal stage once with the breakdown timers; JSON-able summary."""
    from pipeline.loading import load_problem
    from pipeline.stages import optimal
    from pipeline.stages.inputs import StageInputs

    prob = load_problem(problem_path)
    changes = {k: v for k, v in (("grid", grid), ("multistart", multistart)) if v is not None}
    # serial multi-start: the timers live in this process, forked solves would escape them
    cfg = with_grid(prob.config, workers=1, **changes)
    with breakdown(log) as parts:
        c0, w0 = time.process_time(), time.perf_counter()
        res = optimal.run(prob, StageInputs(), cfg)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    s = res.summary or {}
    ms = s.get("multistart", [])
    n = prob.robot.nq
    N = cfg.optimal.grid
    return {"status": res.status, "message": res.message, "wall": wall, "cpu": cpu, "parts": dict(parts),
            "n": n, "N": N, "multistart": cfg.optimal.multistart, "nlp_vars": 1 + (N + 1) * 2 * n + N * n,
            "ode_instructions": prob.robot.fn.ode.n_instructions(),
            "T": s.get("T_star"), "T_direct": (s.get("direct") or {}).get("T"), "method": s.get("method"),
            "pattern": s.get("pattern"), "bang_bang": s.get("bang_bang"),
            "pmp_ok": (s.get("pmp") or {}).get("ok"),
            "plan_residual": (s.get("verification") or {}).get("final_state_residual_inf"),
            "starts": len(ms), "converged": sum(1 for r in ms if str(r.get("status", "")).startswith("Solve_Succeeded")),
            "iterations": sum(int(r.get("iterations", 0) or 0) for r in ms),
            "direct_walls": [r.get("wall_time_s") for r in ms],
            "refine_iterations": (s.get("refined") or {}).get("iterations")}


def stage_profile_subprocess(path, grid, timeout, multistart=None) -> dict:
    """stage_profile in a fresh process with a time limit (a runaway case must not eat the budget).
    On timeout the child is killed and its breakdown log (stderr) says where the time went."""
    from timing import parse_log

    cmd = [sys.executable, str(HERE / "run.py"), "--stage-json", str(path)] + (["--grid", str(grid)] if grid else []) \
        + (["--multistart", str(multistart)] if multistart else [])
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        now = time.time()
        proc.kill()
        out, err = proc.communicate()
        log = parse_log(err, now)
        running = ", ".join(f"{k} (running for {v:.0f} s)" for k, v in log["running"].items())
        done = [c for c in log["calls"] if c[0].startswith("refine")]
        return {"status": "timeout", "wall": float("nan"), "wall_text": f"> {timeout:.0f}",
                "process_wall": time.perf_counter() - t0, "n": None,
                "parts": log["parts"], "calls": log["calls"],
                "message": f"stopped after {timeout:.0f} s in {running or '?'}; "
                           f"{len(done)} refinement call(s) had finished"
                           + (f" ({', '.join(f'{c[1]:.0f} s: {c[2]}' for c in done)})" if done else "")}
    try:
        res = json.loads(out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return {"status": "error", "message": err.strip()[-300:], "wall": float("nan"), "parts": {}}
    res["process_wall"] = time.perf_counter() - t0
    res["calls"] = parse_log(err, time.time())["calls"]
    return res


def bench_scaling(args, report: dict):
    ref8 = reference("exercise_08")["T"]
    rows = []
    for N in args.grids:
        say(f"[scaling] exercise_08, N={N}")
        r = stage_profile_subprocess(ROOT / "problems" / "exercise_08.yaml", N, args.timeout)
        r["err"] = abs(r["T"] - ref8) if r.get("T") is not None else float("nan")
        r["err_direct"] = abs(r["T_direct"] - ref8) if r.get("T_direct") is not None else float("nan")
        say(f"    {r['status']} wall {r.get('wall', float('nan')):.2f} s, T err {r['err']:.1e}, "
            f"direct err {r['err_direct']:.1e}")
        rows.append(r)
    report["scaling_N"] = rows

    jr = []
    refs = {"exercise_06": reference("exercise_06")["T"], "exercise_08": ref8}
    with tempfile.TemporaryDirectory(prefix="bench_arms_") as tmp:
        cases = [("exercise_06 (one-link)", ROOT / "problems" / "exercise_06.yaml", refs["exercise_06"], 1),
                 ("exercise_08 (2R planar)", ROOT / "problems" / "exercise_08.yaml", ref8, 2)]
        for name, arm in robots.ARMS.items():
            if name in args.arms:
                cases.append((f"{name} (benchmarks/robots.py)", robots.write_problem(arm, tmp), None,
                              len(arm["chain"])))
        # default config for every robot, then a single start each
        plan = [(c, None) for c in cases] + [(c, 1) for c in cases]
        for (label, path, T_ref, n), ms in plan:
            say(f"[scaling] joints: {label}, multistart={ms or 'default'}")
            r = stage_profile_subprocess(path, None, args.timeout, multistart=ms)
            r["label"] = label
            r["n"] = r.get("n") or n
            r.setdefault("multistart", ms or "default")
            r["err"] = abs(r["T"] - T_ref) if T_ref is not None and r.get("T") is not None else None
            say(f"    {r['status']} wall {r.get('wall', float('nan')):.2f} s, {r.get('method')}, T={r.get('T')}")
            jr.append(r)
    report["scaling_joints"] = jr


def _refine_calls(r) -> str:
    calls = [c for c in r.get("calls", []) if c[0].startswith("refine")]
    if not calls:
        return "-"
    def one(c):
        it, _, status = (c[2] or "? it, ?").partition(" it, ")
        return f"{c[1]:.2g} / {it}" + ("" if status.startswith("Solve_Succeeded") else f" ({status})")

    return "; ".join(one(c) for c in calls)


def _parts_cells(r):
    parts = r.get("parts", {})
    known = sum(parts.values())
    cells = [f_s(parts.get(k)) for k in PART_ORDER]
    w = r.get("wall", float("nan"))
    cells.append(f_s(max(w - known, 0.0)) if parts and math.isfinite(w) else "-")
    return cells


def render_scaling(report) -> str:
    out = ["## 3. Scaling of the optimal stage", ""]
    out.append("Each case runs `pipeline.stages.optimal.run` once in a fresh process (`run.py --stage-json`), "
               "with the stage's building blocks wrapped by timers (`benchmarks/timing.py: breakdown`) and the "
               "multi-start solved serially (workers 1, so that every solve is timed here); "
               "'other' is the rest of the stage (guesses, bookkeeping). All times in seconds. "
               "Multi-start: every initial torque pattern of `pipeline.optimal.direct.initial_guesses` (up to "
               "`config.optimal.multistart`) is solved.")
    out.append("")
    out.append("### 3a. Grid size N (exercise 8, 2R)")
    out.append("")
    head = ["N", "NLP vars", "stage wall", "CPU"] + list(PART_ORDER) + \
           ["other", "starts ok", "IPOPT it", "T_direct err", "T err", "method"]
    body = []
    for r in report.get("scaling_N", []):
        body.append([r.get("N", "?"), r.get("nlp_vars", "-"), r.get("wall_text") or f_s(r.get("wall")), f_s(r.get("cpu"))] +
                    _parts_cells(r) +
                    [f"{r.get('converged', '-')}/{r.get('starts', '-')}", r.get("iterations", "-"),
                     f_e(r.get("err_direct")), f_e(r.get("err")),
                     r.get("method") or f"{r.get('status')}: {r.get('message', '')}"])
    out += [table(head, body), ""]
    jrows = report.get("scaling_joints", [])
    N0 = next((r.get("N") for r in jrows if r.get("N")), "?")
    out.append(f"### 3b. Number of joints (default config, N = {N0}; then a single start, multistart = 1)")
    out.append("")
    out.append("The 3R planar and the 6R spatial arm are `ChainRobot.from_spec` chains (Pinocchio model, CasADi "
               "RNEA) written as problem YAML to a temporary folder and loaded with `load_problem`, i.e. the "
               "same path as a user's chain problem; kinematic data in `benchmarks/robots.py`. "
               "'ode instr' is the size of the CasADi ODE x' = f(x, Q) the NLP is built from.")
    out.append("")
    head = ["robot", "n", "multistart", "ode instr", "stage wall", "CPU"] + list(PART_ORDER) + \
           ["other", "starts ok", "IPOPT it (direct)", "refine calls: s / IPOPT it", "T [s]", "T err", "method",
            "PMP ok", "plan residual", "message"]
    body = []
    for r in jrows:
        body.append([r["label"], r.get("n", "-"), r.get("multistart", "-"), r.get("ode_instructions", "-"),
                     r.get("wall_text") or f_s(r.get("wall")), f_s(r.get("cpu"))] +
                    _parts_cells(r) +
                    [f"{r.get('converged', '-')}/{r.get('starts', '-')}", r.get("iterations", "-"), _refine_calls(r),
                     f_T(r.get("T")) if r.get("T") is not None else "-", f_e(r.get("err")) if r.get("err") is not None else "n/a",
                     r.get("method") or r.get("status"), r.get("pmp_ok"),
                     f_e(r.get("plan_residual")) if r.get("plan_residual") is not None else "-",
                     (r.get("message") or "").replace("|", "/")[:160]])
    out += [table(head, body), ""]
    return "\n".join(out)


# ---- section 4: closed-loop simulation cost ----------------------------------------------------------
def bench_simcost(args, report: dict):
    import simcost

    from pipeline.loading import load_problem
    from pipeline.stages import optimal
    from pipeline.stages.inputs import StageInputs

    say("[simulation] exercise_08 CTC on the perturbed plant, rtol 1e-10")
    prob = load_problem(ROOT / "problems" / "exercise_08.yaml")
    res = optimal.run(prob, StageInputs(), prob.config)
    from tests.reference import planar_2r

    r = planar_2r.ctc_final_errors()
    refv = np.array(list(r["q"]) + list(r["qd"]))
    rows = simcost.run(prob, res, refv, repeat=args.repeat)
    for row in rows:
        say(f"    {row['method']}: {row['wall_s']:.4f} s, nfev {row['nfev']}, dev {row['dev_vs_reference']:.1e} {row['note']}")
    report["simcost"] = {"rows": rows, "reference": refv.tolist()}


def render_simcost(report) -> str:
    s = report.get("simcost")
    if not s:
        return ""
    rows = s["rows"]
    base = rows[0]["wall_s"] if rows and math.isfinite(rows[0]["wall_s"]) else float("nan")
    out = ["## 4. Closed-loop simulation cost (exercise 8, CTC omega = 20, xi = 1, masses +10 %)", ""]
    out.append("rtol = 1e-10, atol = 1e-12, restart at every switch instant; median of "
               f"{report['args']['repeat']}. 'nfev' counts right-hand-side evaluations. The last column is "
               "max |[e(T), ed(T)] - reference| against `tests/reference/planar_2r.ctc_final_errors` "
               f"(reference e(T), ed(T) = {', '.join(f'{v:.6g}' for v in s['reference'])}).")
    out.append("")
    head = ["method", "wall [s]", "speed-up vs first row", "nfev", "us per RHS eval", "max dev. from reference", "note"]
    body = []
    for r in rows:
        w = r["wall_s"]
        per = (w / r["nfev"] * 1e6) if r.get("nfev") and math.isfinite(w) else float("nan")
        body.append([r["method"], f_s(w), f_x(base / w) if math.isfinite(w) else "-", r.get("nfev") or "-",
                     f"{per:.1f}" if math.isfinite(per) else "-", f_e(r["dev_vs_reference"]), r.get("note", "")])
    out += [table(head, body), ""]
    return "\n".join(out)


# ---- section 5: profile ---------------------------------------------------------------------------------
def bench_profile(args, report: dict):
    from pipeline.loading import load_problem
    from pipeline.stages import optimal
    from pipeline.stages.inputs import StageInputs

    say("[profile] optimal stage, exercise_08")
    prob = load_problem(ROOT / "problems" / "exercise_08.yaml")
    optimal.run(prob, StageInputs(), prob.config)  # warm
    pr = cProfile.Profile()
    w0 = time.perf_counter()
    pr.enable()
    optimal.run(prob, StageInputs(), prob.config)
    pr.disable()
    wall = time.perf_counter() - w0
    buf = io.StringIO()
    st = pstats.Stats(pr, stream=buf)
    st.sort_stats("cumulative").print_stats(r"pipeline|casadi\.py:.*(__call__|nlpsol|integrator)|solve_ivp", 25)
    text = buf.getvalue()
    keep = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("   Ordered") and "List reduced" not in ln]
    report["profile"] = {"wall": wall, "text": "\n".join(keep[-40:])}


def render_profile(report) -> str:
    p = report.get("profile")
    if not p:
        return ""
    return "\n".join(["## 5. Where the optimal stage's time goes (cProfile, exercise 8, warm)", "",
                      f"Wall time under the profiler: {p['wall']:.2f} s. Rows filtered to the pipeline's own "
                      "functions, CasADi calls, nlpsol/integrator construction and solve_ivp; sorted by cumulative time.",
                      "", "```", p["text"], "```", ""])


# ---- headlines ------------------------------------------------------------------------------------------
def render_headlines(report) -> str:
    """A few numbers pulled from the sections below (same run)."""
    import statistics as st

    out = ["## Headlines (this run)", ""]
    ex = report.get("exercises") or []
    if ex:
        e_ours = max(r["err"] for r in ex)
        e1 = [r["rockit100"]["err"] for r in ex]
        e4 = [r["rockit400"]["err"] for r in ex]
        r1 = [r["rockit100"]["wall"] / r["stages"]["optimal"] for r in ex]
        r4 = [r["rockit400"]["wall"] / r["stages"]["optimal"] for r in ex]
        out.append(f"- T error vs the independent references, exercises 06-09: ours <= {e_ours:.1e} s; "
                   f"rockit N=100 {min(e1):.1e} ... {max(e1):.1e} s, N=400 {min(e4):.1e} ... {max(e4):.1e} s.")
        out.append(f"- Wall time: our whole optimal stage {min(r['stages']['optimal'] for r in ex):.2f} ... "
                   f"{max(r['stages']['optimal'] for r in ex):.2f} s; rockit N=100 is {min(r1):.1f}x ... {max(r1):.1f}x "
                   f"and N=400 {min(r4):.0f}x ... {max(r4):.0f}x slower.")
        e8 = next((r for r in ex if r["pid"] == "exercise_08" and r.get("stage_alone")), None)
        if e8:
            a, s1 = e8["stage_alone"]["auto"], e8["stage_alone"]["1"]
            verdict = "meets" if a["median"] <= 0.1 else "misses"
            out.append(f"- Optimal stage of exercise 8 alone, warm: median {a['median'] * 1e3:.0f} ms (best "
                       f"{a['best'] * 1e3:.0f} ms) with the multi-start on the usable cores, {s1['median'] * 1e3:.0f} ms "
                       f"serially: {verdict} the 100 ms target.")
    p = report.get("process")
    if p:
        pw = st.median(p["pipeline"]["wall"])
        solve = p["rockit_process"]["solve"].get("wall_time_s", float("nan"))
        rw = st.median(p["rockit_process"]["wall"])
        out.append(f"- `pipeline run problems/exercise_08.yaml` (whole process, report included) {pw:.2f} s vs one "
                   f"rockit N=100 solve {solve:.2f} s (setup + solve; ratio rockit/pipeline {solve / pw:.2f}) and "
                   f"the rockit process {rw:.2f} s (ratio {rw / pw:.2f}); pipeline / rockit process = "
                   f"{pw / rw:.2f} against the 0.3 target: {'meets' if pw / rw <= 0.3 else 'misses'} it.")
    sN = [r for r in report.get("scaling_N", []) if math.isfinite(r.get("wall", float("nan")))]
    if len(sN) >= 2:
        a, b = sN[0], sN[-1]
        out.append(f"- Grid: N = {a['N']} -> {b['N']} takes the optimal stage (ex. 8) from {a['wall']:.2f} to "
                   f"{b['wall']:.2f} s (direct solves {a['parts'].get('direct solves', 0):.2f} -> "
                   f"{b['parts'].get('direct solves', 0):.2f} s); the answer's error stays "
                   f"{max(r['err'] for r in sN):.1e} s while the grid's own error goes "
                   f"{a['err_direct']:.1e} -> {b['err_direct']:.1e} s.")
    sj = [r for r in report.get("scaling_joints", []) if r.get("multistart") == 1]
    if sj:
        cells = []
        for r in sj:
            w = r.get("wall_text") or f"{r.get('wall', float('nan')):.2f}"
            ref = r.get("parts", {}).get("refine (RK6 shooting)")
            cells.append(f"n = {r.get('n')}: {w} s" + (f" (refinement {ref:.2f} s)" if ref is not None else ""))
        out.append("- Joints, one start each: " + "; ".join(cells) + ".")
    s = report.get("simcost")
    if s and s["rows"]:
        rows = [r for r in s["rows"] if math.isfinite(r["wall_s"])]
        if rows:
            fast = min(rows, key=lambda r: r["wall_s"])
            out.append(f"- Closed-loop simulation at rtol 1e-10: {rows[0]['method']} {rows[0]['wall_s'] * 1e3:.1f} ms, "
                       f"{fast['method']} {fast['wall_s'] * 1e3:.2f} ms ({rows[0]['wall_s'] / fast['wall_s']:.0f}x).")
    out += script_headlines(report)
    out.append("")
    return "\n".join(out)


# ---- stand-alone scripts (tracking within the actuator, sweeps) -----------------------------------------
SCRIPTS = {  # section -> (title, command line); each script prints its targets and ratios itself
    "tracking": [("QP step, 7 joints (law qp)", ["benchmarks/qp_step.py"]),
                 ("1 s closed loop of a 6-joint arm at 1 kHz (law qp)", ["benchmarks/closed_loop_6dof.py"])],
    "sweep": [("Monte Carlo sweep of exercise 8 (replay, ctc, ctc_saturated)", ["benchmarks/sweep.py"])],
    "realarms": [("Real arms from their URDF: UR5 and Panda against rockit, TOPP-RA, ruckig; cost against joints",
                  ["benchmarks/real_arms.py"])],
}


def _run_group(cmd: list[str], env: dict, timeout: float) -> subprocess.CompletedProcess:
    """subprocess.run in a session of its own: on timeout the whole process group is ended (a
    script's own children, e.g. real_arms.py's rockit solves, would outlive a plain kill and load
    the machine for the sections after it), then the timeout is raised as subprocess.run does."""
    import signal

    with subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          start_new_session=True) as p:
        try:
            out, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)  # the group we started, nothing else
            p.communicate()
            raise
    return subprocess.CompletedProcess(cmd, p.returncode, out, err)


def bench_scripts(args, report: dict, section: str):
    """Run each script of ``section`` in a fresh process; keep its printout for the report."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    out = report.setdefault("scripts", [])
    for title, cmd in SCRIPTS[section]:
        say(f"[{section}] {title}")
        # the sweep runs 10^4 samples twice (1 and 2 workers), the real arms three rockit cases at
        # N = 100 and 400 (up to 10 min each): give them their own, longer limits (measured: the
        # three real-arm cases passed 1800 s)
        long = {"sweep": 1800.0, "realarms": 4800.0}.get(section, 0.0)
        proc = _run_group([sys.executable, *cmd], env, max(args.timeout, long))
        text = (proc.stdout + (proc.stderr if proc.returncode else "")).strip()
        for line in text.splitlines()[-4:]:
            say("    " + line)
        out.append({"section": section, "title": title, "cmd": " ".join(["python", *cmd]), "rc": proc.returncode,
                    "text": text})


def reused_scripts(path: Path, sections: set[str]) -> list[dict]:
    """``--reuse-scripts FILE``: the stand-alone scripts' entries of the sections not run now, read
    back from an earlier results/benchmarks.md (its '### title', command and output block), each
    marked with that run's date: e.g. the real arms (most of a full run) measured while the machine
    was otherwise idle, the fast sections re-run alone."""
    import re

    text = path.read_text()
    when = re.search(r"^Generated by .*? on (.*?) in \d+ s\.", text, re.M)
    label = f"the run of {when.group(1)}" if when else f"an earlier run ({path.name})"
    out = []
    for section, scripts in SCRIPTS.items():
        if section in sections:
            continue
        for title, cmd in scripts:
            m = re.search(r"^### " + re.escape(title) + r"\n\n`([^`]*)`(?: \(exit (\d+)\))?\n\n```\n(.*?)\n```", text,
                          re.M | re.S)
            if m is None:
                raise SystemExit(f"{path}: no output of '{title}' to reuse")
            out.append({"section": section, "title": f"{title} (from {label})", "cmd": m.group(1),
                        "rc": int(m.group(2) or 0), "text": m.group(3)})
    return out


def render_scripts(report) -> str:
    runs = report.get("scripts", [])
    if not runs:
        return ""
    lines = ["## 6. Tracking within the actuator, sweeps, and real arms", "",
             "Each entry is a stand-alone script run in a fresh process in this same session; it prints its own "
             "targets and ratios.", ""]
    for r in runs:
        lines += [f"### {r['title']}", "", f"`{r['cmd']}`" + (f" (exit {r['rc']})" if r["rc"] else ""), "", "```",
                  r["text"], "```", ""]
    return "\n".join(lines)


def script_headlines(report) -> list[str]:
    """The lines of the scripts that state a target."""
    out = []
    for r in report.get("scripts", []):
        hits = [ln.strip() for ln in r["text"].splitlines() if "target" in ln]
        if hits:
            out.append(f"- {r['title']}: " + "; ".join(hits[:2]))
    return out


# ---- driver --------------------------------------------------------------------------------------------
def render(report) -> str:
    m = report["machine"]
    lines = ["# Benchmarks", "",
             f"Generated by `python benchmarks/run.py{' ' + ' '.join(report['argv']) if report['argv'] else ''}` "
             f"on {report['date']} in {report['elapsed']:.0f} s. See benchmarks/README.md for what each table means.",
             "", "## Machine", "",
             table(["item", "value"], [[k, v] for k, v in m.items()] +
                   [["load average (1, 5, 15 min) at start", report["load_start"]],
                    ["load average at end", report["load_end"]]]),
             "", "rockit and the reference solvers run single-threaded; the pipeline uses the usable cores "
             "where it pays (forked multi-start solves, the baselines stage and the misprint checks in a forked "
             "process), so its CPU time (all processes) can exceed its wall time. A load average above the core "
             "count means the machine was shared with other jobs while measuring, which inflates wall times "
             "(CPU times less so) but affects both sides of every same-run ratio.", ""]
    for f in report.get("failed_sections", []):
        lines += [f"**Section failed**: {f}", ""]
    lines.append(render_headlines(report))
    if "exercises" in report:
        lines.append(render_exercises(report))
    lines.append(render_process(report))
    if "scaling_N" in report:
        lines.append(render_scaling(report))
    lines.append(render_simcost(report))
    lines.append(render_profile(report))
    lines.append(render_scripts(report))
    return "\n".join(lines).rstrip() + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="pipeline benchmarks (writes results/benchmarks.md)")
    ap.add_argument("--quick", action="store_true", help="fewer repeats and grids (smoke run)")
    ap.add_argument("--out", type=Path, default=OUT, help="the markdown to write (default: results/benchmarks.md)")
    ap.add_argument("--sections", default="exercises,process,scaling,simcost,profile,tracking,sweep,realarms",
                    help="comma-separated subset (realarms is most of the 4839 s the committed full run took)")
    ap.add_argument("--timeout", type=float, default=300.0, help="per scaling case, seconds (then killed)")
    ap.add_argument("--no-6r", action="store_true", help="skip the 6-joint arm")
    ap.add_argument("--reuse-scripts", type=Path, default=None,
                    help="an earlier benchmarks.md: its stand-alone scripts' output for the sections not run now")
    ap.add_argument("--stage-json", help=argparse.SUPPRESS)
    ap.add_argument("--grid", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--multistart", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--stage-timing", help=argparse.SUPPRESS)
    ap.add_argument("--workers", default="auto", help=argparse.SUPPRESS)
    ap.add_argument("--repeat-stage", type=int, default=9, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.stage_timing:  # child mode of bench_exercises: the optimal stage alone, warm
        from pipeline.loading import load_problem
        from pipeline.stages import optimal
        from pipeline.stages.inputs import StageInputs

        prob = load_problem(args.stage_timing)
        cfg = with_grid(prob.config, workers=args.workers if args.workers == "auto" else int(args.workers))
        optimal.run(prob, StageInputs(), cfg)  # warm-up: IPOPT loaded, per-model functions built
        _, t_ = timed(lambda: optimal.run(prob, StageInputs(), cfg), repeat=args.repeat_stage)
        print(json.dumps({"median": t_.median, "best": t_.best, "walls": t_.wall, "cpu": t_.cpu}))
        return 0
    if args.stage_json:  # child mode of stage_profile_subprocess
        def log(line):
            print(line, file=sys.stderr, flush=True)

        print(json.dumps(stage_profile(args.stage_json, args.grid, args.multistart, log), default=float))
        return 0

    args.repeat = 1 if args.quick else 3
    args.stage_repeat = 3 if args.quick else 9
    args.rockit_repeat = 1 if args.quick else 3
    args.process_repeat = 1 if args.quick else 3
    args.grids = (25, 100, 400) if args.quick else (25, 50, 100, 200, 400, 800)
    args.arms = ("planar_3r",) if args.no_6r else ("planar_3r", "ur5_like_6r")
    sections = set(args.sections.split(","))

    tic = time.perf_counter()
    report = {"argv": list(argv if argv is not None else sys.argv[1:]), "machine": machine(ROOT),
              "load_start": loadavg(), "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
              "args": {"repeat": args.repeat, "rockit_repeat": args.rockit_repeat, "stage_repeat": args.stage_repeat}}
    say("machine: " + ", ".join(f"{k}={v}" for k, v in report["machine"].items()))

    # warm-up: first CasADi/IPOPT/scipy use and imports, outside every clock
    from pipeline.loading import load_problem
    from pipeline.runner import run_problem

    run_problem(load_problem(ROOT / "problems" / "exercise_06.yaml"))

    steps = [("exercises", bench_exercises), ("process", bench_process), ("scaling", bench_scaling),
             ("simcost", bench_simcost), ("profile", bench_profile),
             ("tracking", lambda a, r: bench_scripts(a, r, "tracking")),
             ("sweep", lambda a, r: bench_scripts(a, r, "sweep")),
             ("realarms", lambda a, r: bench_scripts(a, r, "realarms"))]
    for name, fn in steps:
        if name in sections:
            try:  # one failing section is reported, and does not cost the others their numbers
                fn(args, report)
            except Exception as exc:  # noqa: BLE001 - a benchmark row, not a result
                report.setdefault("failed_sections", []).append(f"{name}: {type(exc).__name__}: {exc}"[:300])
                say(f"[{name}] FAILED: {exc}")
    if args.reuse_scripts is not None:
        report.setdefault("scripts", []).extend(reused_scripts(args.reuse_scripts, sections))
    report["load_end"] = loadavg()
    report["elapsed"] = time.perf_counter() - tic
    text = render(report)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print()
    print(text)
    say(f"wrote {args.out} ({report['elapsed']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
