"""Real arms from their URDF (issue 9): ours against rockit, TOPP-RA and ruckig on the same robot,
limits and task, and the optimal stage's cost against the number of joints.

    python benchmarks/real_arms.py [--no-rockit] [--rockit-timeout S]

Cases: problems/ur5_pick_place.yaml (example-robot-data UR5, URDF torque limits),
problems/panda_pick_place.yaml (Franka Panda, fingers locked; the refinement moves switches of
different joints past each other, optimal.switch_times), and
problems/ur5_pick_place_velocity_limits.yaml and problems/panda_pick_place_velocity_limits.yaml
(the arms within the URDF's torque and velocity limits, and the Panda's joint ranges, which
rockit, TOPP-RA and ruckig get too; our answer there is a direct solution, not certified).

Per case:
* **ours**: the whole optimal stage (multi-start, refinement, maximum-principle check) in a fresh
  process with the shipped configuration (forked starts on the usable cores), the median of
  REPEATS = 3 such processes;
* **rockit N = 100**: benchmarks/rockit_ocp.py, the same dynamics (``robot.fn.ode``), free T,
  multiple shooting with RK4 (M = 2), IPOPT, in a fresh process with a time limit; N = 400 is
  run only when N = 100 took under 150 s (IPOPT's time grows ~N^1.5..2: 400 would pass 10 min);
* **TOPP-RA** along the straight joint path and along our optimum's own path, and **ruckig** with
  per-joint kinematic limits derived from the torque limits (pipeline.optimal.baselines): T, the
  peak of the true inverse-dynamics torque over its limit, wall time.

* **fine grids** (velocity-limited cases): benchmarks/fine_grid.py, the same collocation OCP on
  96 and 192 intervals (IPOPT up to 600 s each), each path re-timed within every limit as our
  stage does; rockit's row gives the peak |qd| / v on its integrator grid refined 8 x (its limits
  hold at the nodes only).

"distance" is T - T_ref, relative: T_ref is our certified optimum where there is one (the finest
solution: exact switch times, verified by the maximum principle); for the velocity-limited cases,
whose optimum is not certified, it is the smallest T of a plan verified within every limit in the
table (an upper bound on T*, not T*). Prints markdown tables; nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CASES = [("UR5 (6 joints)", ROOT / "problems" / "ur5_pick_place.yaml"),
         ("Panda (7 joints)", ROOT / "problems" / "panda_pick_place.yaml"),
         ("UR5 within its velocity limits", ROOT / "problems" / "ur5_pick_place_velocity_limits.yaml"),
         ("Panda within its velocity limits", ROOT / "problems" / "panda_pick_place_velocity_limits.yaml")]
FINE_GRIDS = "96,192"  # benchmarks/fine_grid.py on the velocity-limited cases
SCALING = [("exercise 6 (1 joint)", ROOT / "problems" / "exercise_06.yaml"),
           ("exercise 8 (2R planar)", ROOT / "problems" / "exercise_08.yaml"),
           ("UR5, wrist locked (3 joints)", None),
           ("UR5 (6 joints)", ROOT / "problems" / "ur5_pick_place.yaml"),
           ("Panda (7 joints)", ROOT / "problems" / "panda_pick_place.yaml")]


REPEATS = 3  # fresh processes per case of ours


def child(cmd: list[str], timeout: float) -> tuple[dict | None, float, str]:
    """Run a child process; (its last JSON line or None, wall s, why not)."""
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, *cmd], cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, time.perf_counter() - t0, f"stopped after {timeout:.0f} s"
    wall = time.perf_counter() - t0
    try:
        return json.loads(proc.stdout.strip().splitlines()[-1]), wall, ""
    except (ValueError, IndexError):
        return None, wall, (proc.stderr.strip().splitlines() or ["no output"])[-1][:120]


def ours(path: Path, timeout: float = 600.0) -> dict:
    code = ("import json, sys, time; from pipeline.loading import load_problem; from pipeline.stages import optimal; "
            "from pipeline.stages.inputs import StageInputs; "
            "p = load_problem(sys.argv[1]); t = time.perf_counter(); r = optimal.run(p, StageInputs(), p.config); "
            "w = time.perf_counter() - t; s = r.summary or {}; "
            "print(json.dumps({'status': r.status, 'wall': w, 'T': s.get('T_star'), 'n': p.robot.nq, "
            "'verified': (s.get('certificate') or {}).get('verified'), "
            "'limits_ok': (s.get('certificate') or {}).get('limits_ok'), 'message': r.message[:160]}))")
    runs = []
    for _ in range(REPEATS):  # the machine's speed varies by the hour: the median of fresh processes
        out, wall, why = child(["-c", code, str(path)], timeout)
        if out is None:
            return {"status": "error", "message": why, "wall": wall}
        runs.append(out)
    walls = sorted(r["wall"] for r in runs)
    return {**runs[-1], "wall": walls[len(walls) // 2], "walls": [r["wall"] for r in runs]}


def locked_ur5(tmp: Path) -> Path:
    text = (ROOT / "problems" / "ur5_pick_place.yaml").read_text()
    text = text.replace("  params: {ee_frame: tool0}",
                        "  params: {ee_frame: tool0}\n  locked_joints: {wrist_1_joint: -1.57, wrist_2_joint: 0.0, "
                        "wrist_3_joint: 0.0}")
    text = text.replace("start: {q: [0, -1.57, 0, -1.57, 0, 0]}", "start: {q: [0, -1.57, 0]}")
    text = text.replace("goal: {q: [1.2, -1.0, 1.0, -1.2, 1.0, 0.8]}", "goal: {q: [1.2, -1.0, 1.0]}")
    path = tmp / "ur5_wrist_locked.yaml"
    path.write_text(text)
    return path


def baselines(path: Path) -> list[dict]:
    """TOPP-RA (straight, along our optimum) and ruckig, in this process (after our stage ran)."""
    from pipeline.loading import load_problem
    from pipeline.optimal import baselines as bl
    from pipeline.stages import optimal
    from pipeline.stages.inputs import StageInputs

    p = load_problem(path)
    res = optimal.run(p, StageInputs(), p.config)
    rows = []
    plan = res.plan.trajectory if res.plan is not None else None
    vel = p.velocity_limits if p.spec.stages.optimal.state_limits else None  # the limits our stage planned within
    calls = [("TOPP-RA, straight joint path", lambda: bl.toppra_straight(p.robot, p.q0, p.qf, p.limits,
                                                                          velocity_limits=vel)),
             ("ruckig, kinematic limits from the torque limits",
              lambda: bl.ruckig_kinematic(p.robot, p.q0, p.qf, p.limits, velocity_limits=vel))]
    if plan is not None:
        calls.insert(1, ("TOPP-RA, along our optimum's path", lambda: bl.toppra_along(p.robot, plan, p.limits,
                                                                                     velocity_limits=vel)))
    for name, fn in calls:
        t0 = time.perf_counter()
        b = fn()
        rows.append({"method": name, "T": b.T, "wall": time.perf_counter() - t0, "status": b.status,
                     "peak_ratio": getattr(b, "peak_ratio", None)})
    return rows


def fine_grid(path: Path) -> list[dict]:
    """Rows of benchmarks/fine_grid.py (its plans are feasible: verified within every limit)."""
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "benchmarks/fine_grid.py", str(path), "--grids", FINE_GRIDS,
                               "--timeout", "600"], cwd=ROOT, capture_output=True, text=True, timeout=2400)
    except subprocess.TimeoutExpired:
        return [{"method": "fine grids", "T": None, "wall": time.perf_counter() - t0, "status": "stopped after 2400 s"}]
    rows = []
    for line in proc.stdout.splitlines():
        try:
            g = json.loads(line)
        except ValueError:
            continue
        if g.get("T_plan") is None:
            continue
        excess = max(g["limits_excess"].values())
        ok = excess <= 1e-6 and g["goal_residual_scaled"] <= 1e-8
        rows.append({"method": f"our collocation N = {g['N']}, its path re-timed (fine_grid.py)", "T": g["T_plan"],
                     "wall": g["solve_wall_s"], "feasible": ok,
                     "status": f"IPOPT {g['status']} ({g['iterations']} iterations), direct T {g['T_direct']:.10g}; "
                               f"plan {'within' if ok else 'NOT within'} every limit (largest excess {excess:+.1e})"})
    if not rows:
        rows.append({"method": "fine grids", "T": None, "wall": time.perf_counter() - t0,
                     "status": "failed: " + ((proc.stderr.strip().splitlines() or ["no output"])[-1][:120])})
    return rows


def fmt(v, spec=".6g") -> str:
    return "-" if v is None else (format(v, spec) if isinstance(v, (int, float)) else str(v))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-rockit", action="store_true")
    ap.add_argument("--rockit-timeout", type=float, default=600.0)
    a = ap.parse_args(argv)
    import tempfile

    print("### Ours against rockit, TOPP-RA and ruckig\n")
    print("| robot | method | T [s] | T - T_ref (relative) | wall [s] | status |")
    print("|---|---|---|---|---|---|")
    headline = []
    for label, path in CASES:
        o = ours(path)
        headline.append((label, o))
        velocity = "velocity" in label
        rows = [{"method": "ours (optimal stage, certified)" if o.get("verified") else "ours (optimal stage)",
                 "T": o.get("T"), "wall": o.get("wall"), "feasible": bool(o.get("limits_ok")),
                 "status": o.get("status") + ("" if o.get("verified") else f": {o.get('message', '')}")}]
        if not a.no_rockit:
            for N in (100, 400):
                r, wall, why = child(["benchmarks/rockit_ocp.py", str(path), "--N", str(N)], a.rockit_timeout)
                peak = (r or {}).get("peak_speed_ratio")
                rows.append({"method": f"rockit N = {N} (RK4, M = 2)", "T": (r or {}).get("T"),
                             "wall": (r or {}).get("wall_time_s", wall),
                             "status": (r or {}).get("status", why) + ("" if peak is None else
                                                                     f", peak speed / limit {peak:.4f} between its nodes")})
                if r is None or (r.get("wall_time_s") or wall) > 150.0:
                    rows.append({"method": "rockit N = 400", "T": None, "wall": None,
                                 "status": "not run: N = 100 took over 150 s (400 would exceed 10 min)"}) if N == 100 else None
                    break
        if velocity:
            rows += fine_grid(path)
        try:
            for b in baselines(path):
                b["status"] = f"{b['status']}, peak torque / limit {fmt(b['peak_ratio'], '.3f')}"
                rows.append(b)
        except Exception as exc:  # noqa: BLE001 - a benchmark row, not a result
            rows.append({"method": "baselines", "T": None, "wall": None, "status": f"failed: {exc}"[:120]})
        Ts = o.get("T") if o.get("verified") else min(
            (r["T"] for r in rows if r.get("feasible") and r.get("T") is not None), default=None)
        for r in rows:
            dist = None if Ts is None or r.get("T") is None else (r["T"] - Ts) / Ts
            print(f"| {label} | {r['method']} | {fmt(r.get('T'), '.10g')} | {fmt(dist, '+.2e')} | "
                  f"{fmt(r.get('wall'), '.2f')} | {r.get('status')} |")
    print("\n### The optimal stage against the number of joints\n")
    print("| robot | joints | status | certified | T* [s] | wall [s] |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="bench_real_") as tmp:
        measured = {str(path): o for (_, path), (_, o) in zip(CASES, headline)}  # the same runs as above
        for label, path in SCALING:
            o = measured.get(str(path)) or ours(path if path is not None else locked_ur5(Path(tmp)))
            print(f"| {label} | {fmt(o.get('n'))} | {o.get('status')} | {fmt(o.get('verified'))} | "
                  f"{fmt(o.get('T'), '.10g')} | {fmt(o.get('wall'), '.2f')} |")
    print()
    for label, o in headline:
        met = o.get("status") == "ok" and o.get("verified") and (o.get("wall") or 1e9) <= 5.0
        runs = ", ".join(fmt(w, '.2f') for w in o.get("walls", []))
        print(f"{label}: optimal stage {fmt(o.get('wall'), '.2f')} s (median of {runs}), status {o.get('status')}, certified "
              f"{fmt(o.get('verified'))}; target 5 s, ok, certified ({'issue 10' if 'velocity' in label else 'issue 9'}): "
              f"{'met' if met else 'not met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
