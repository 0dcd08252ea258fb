"""Smoke tests of the benchmark scripts that benchmarks/run.py runs (benchmarks/ is not a package):
each script's measuring function is called on a tiny case, so that a change of a pipeline API the
script calls fails here rather than in a 50-minute benchmark run. Nothing here times anything;
every expected value comes from an independent reference or from the design a docstring states.

Not covered: the rockit solves of real_arms.py (benchmarks/rockit_ocp.py, minutes on the real
arms) and its main() over the UR5 and Panda cases; sweep.py's cluster runs on worker processes
(its main runs here with the cluster's workers in this process).
"""

from __future__ import annotations

import importlib.util
import json
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "benchmarks"
PROBLEMS = ROOT / "problems"


@lru_cache(maxsize=None)
def _script(name: str):
    """benchmarks/<name>.py as a module (not run as a script: its main() is not called)."""
    spec = importlib.util.spec_from_file_location(f"benchmark_script_{name}", BENCH / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def one_link_T_star() -> float:
    # tests/reference/one_link: scipy shooting on the switching time of exercise 6 (its own model)
    from tests.reference import one_link

    return float(one_link.time_optimal()["T_star"])


# ---- qp_step.py ------------------------------------------------------------------------------------
def test_qp_step_every_step_is_counted(monkeypatch, capsys):
    qs = _script("qp_step")
    # the script's design (its docstring): the target Q_ref lies outside the torque box on every
    # step, so no step is answered by Q_ref itself: each is either OSQP or the previous active set
    forced = qs.bench(7, 40, 0, force_osqp=True)
    # force_osqp forgets the active set before each step: every step goes through OSQP (exactly)
    assert forced["osqp_fraction"] == 1.0 and forced["reused_fraction"] == 0.0
    assert forced["iterations_mean"] >= 1.0  # an OSQP solve takes at least one ADMM iteration
    warm = qs.bench(7, 40, 0, force_osqp=False)
    # OSQP or reused on every step: the two fractions of 40 steps add up to 1 (to rounding, 1e-12)
    assert abs(warm["osqp_fraction"] + warm["reused_fraction"] - 1.0) <= 1e-12
    monkeypatch.setattr(sys, "argv", ["qp_step.py", "--steps", "20", "--repeats", "1"])
    qs.main()
    out = capsys.readouterr().out
    # both tables printed (warm, and every step through OSQP)
    assert sum(ln.startswith("  whole step") for ln in out.splitlines()) == 2


# ---- closed_loop_6dof.py ----------------------------------------------------------------------------
def test_closed_loop_6dof_reaches_the_goal(capsys):
    import pipeline

    c6 = _script("closed_loop_6dof")
    rate, T = 1000.0, 1.0
    doc = c6.problem(rate, T)
    del doc["perturbation"]  # plant = the controller's model: only the zero-order hold leaves an error
    p = pipeline.load(doc)
    plan = pipeline.run(p, stages=["reference"]).plan
    r = c6.closed_loop(p, plan, rate, "fixed")
    x_T, n = np.asarray(r["x_T"], float), p.robot.nq
    assert np.all(np.isfinite(x_T))
    # exact model, e(0) = 0: the error is the hold's. The cubic's jerk is |q'''| = 12 |dq| / T^3
    # <= 14.4 rad/s^3 (|dq| <= 1.2 rad), a hold of h = 1 ms misses the acceleration by ~ h |q'''| / 2
    # = 7e-3 rad/s^2, which the loop turns into e ~ 7e-3 / kP = 2e-5 rad (kP = 400) and
    # ed ~ 7e-3 / kD = 2e-4 rad/s (kD = 40): bounds 1e-3 rad and 5e-3 rad/s leave a factor > 20
    assert np.max(np.abs(x_T[:n] - p.xf[:n])) <= 1e-3
    assert np.max(np.abs(x_T[n:] - p.xf[n:])) <= 5e-3
    # a zero-order hold evaluates the law once per sample period on [0, T): rate * T calls, and
    # TorqueQP.solve answers each call one way: Q_ref itself, the previous active set, or OSQP
    st = r["osqp"]
    assert r["controller_calls"] == round(rate * T)
    assert st["interior_calls"] + st["active_set_reused_calls"] + st["osqp_calls"] == r["controller_calls"]
    c6.report("fast path (sampled: fixed)", [r])
    assert "OSQP: {" in capsys.readouterr().out


# ---- simcost.py ------------------------------------------------------------------------------------
def test_simcost_rows_agree_with_the_reference():
    from pipeline.loading import load_problem
    from pipeline.stages import optimal
    from pipeline.stages.inputs import StageInputs
    from tests.reference import planar_2r

    simcost = _script("simcost")
    prob = load_problem(PROBLEMS / "exercise_08.yaml")
    res = optimal.run(prob, StageInputs(), prob.config)
    # tests/reference/planar_2r: its own model and DOP853 run of the same computed-torque loop
    r = planar_2r.ctc_final_errors()
    ref = np.array(list(r["q"]) + list(r["qd"]))
    # a 10 % mass error leaves errors of order 1e-2 rad and 1 rad/s: a 1e-6 agreement is not trivial
    assert np.max(np.abs(ref)) > 1e-3
    rows = simcost.run(prob, res, ref, repeat=1)
    assert len(rows) == 6  # 1a, 1b (scipy), 2 (SX, JIT), 3 (CVODES bare, integrate): the docstring's list
    for row in rows:
        if row["note"].startswith("skipped"):  # the JIT row, on a machine without a C compiler
            continue
        assert "failed" not in row["note"] and "not usable" not in row["note"], row
        # every path integrates at rtol 1e-10, atol 1e-12 a loop whose errors decay (omega = 20):
        # integration errors stay far below 1e-6, the bound on |e(T) - e_ref(T)| per component
        assert row["dev_vs_reference"] <= 1e-6, row


# ---- sweep.py --------------------------------------------------------------------------------------
def test_sweep_main_rows(monkeypatch, capsys):
    import distributed

    import pipeline.sweep.execute as ex

    sweep = _script("sweep")
    real_cluster, real_execute = distributed.LocalCluster, ex.execute

    def in_process(**kw):
        # the script's 2-worker cluster, with one worker thread in this process (no worker
        # processes to start, each computing the plan again); the same client and scheduler path
        kw.pop("env", None)
        return real_cluster(**{**kw, "n_workers": 1, "processes": False, "protocol": "tcp://"})

    calls = []

    def recording(problem, names, values, *args, **kw):  # execute, keeping what it returned
        out = real_execute(problem, names, values, *args, **kw)
        calls.append((len(values), out))
        return out

    N = 5  # more than the warm-up calls' 2 and 4 samples, so that the full sweeps are told apart
    monkeypatch.setattr(distributed, "LocalCluster", in_process)
    monkeypatch.setattr(ex, "execute", recording)
    monkeypatch.setenv("PIPELINE_SWEEP_JIT", "0")  # --no-jit sets it; monkeypatch restores it after
    monkeypatch.setattr(sys, "argv", ["sweep.py", "--samples", str(N), "--no-jit"])
    sweep.main()  # asserts itself that the cluster's sweep returns N rows, all ok
    out = capsys.readouterr().out
    assert "1 worker (in process)" in out and "2 workers" in out
    full = [e for n, e in calls if n == N]
    assert len(full) == 2  # the in-process sweep and the cluster's, on all N samples
    for e in full:
        # one row per sample and grid point (one point, [{}]), every sample once, all ok
        assert sorted(r["sample"] for r in e.rows) == list(range(N))
        assert all(r["status"] == "ok" for r in e.rows)
    # pipeline/sweep/execute.py: "The answers never depend on the number of workers" (samples are
    # stacked by their global index): the same metrics to the bit in process and on the cluster
    a, b = full
    assert [r["metrics"] for r in a.rows] == [r["metrics"] for r in b.rows]


# ---- real_arms.py and fine_grid.py -----------------------------------------------------------------
def test_real_arms_ours_on_exercise_6(monkeypatch, one_link_T_star):
    real_arms = _script("real_arms")
    monkeypatch.setattr(real_arms, "REPEATS", 1)  # one fresh process instead of three
    o = real_arms.ours(PROBLEMS / "exercise_06.yaml")
    assert o["status"] == "ok" and o["verified"] and o["n"] == 1, o
    # both solve the same one-switch bang-bang problem to tolerances <= 1e-12: 1e-8 s leaves room
    assert abs(o["T"] - one_link_T_star) <= 1e-8


def test_real_arms_baselines_on_exercise_6(one_link_T_star):
    real_arms = _script("real_arms")
    rows = {r["method"]: r for r in real_arms.baselines(PROBLEMS / "exercise_06.yaml")}
    assert len(rows) == 3 and all(r["status"] == "ok" for r in rows.values()), rows
    for name, r in rows.items():
        if name.startswith("TOPP-RA"):
            # one joint: the straight path is the optimum's path; TOPP-RA on 200 grid points places
            # the one switch to within a grid interval (T / 200 = 0.5 %): within 1 % of T*, and no
            # shorter than T* but for its limits holding at the grid points only (1e-3)
            assert one_link_T_star * (1 - 1e-3) <= r["T"] <= one_link_T_star * 1.01, r
        else:
            # ruckig's motion keeps within the torque limits: no shorter than the minimum time
            assert r["peak_ratio"] <= 1.0 + 1e-9 and r["T"] >= one_link_T_star * (1 - 1e-9), r


def test_fine_grid_through_real_arms(monkeypatch, tmp_path):
    from pipeline.loading import load_problem
    from tests.reference import planar_2r, state_arcs

    real_arms = _script("real_arms")
    # the 2R within |qd| <= 8 rad/s on collocation (the real arms' transcription, whose path
    # fine_grid.py re-times), one start, a 48-interval finer grid, and one fine grid of 32
    src = PROBLEMS / "planar_2r_velocity_limits.yaml"
    path = tmp_path / "planar_2r_collocation.yaml"
    path.write_text(src.read_text() + "config:\n  optimal: {transcription: collocation, fallback_grid: 48, "
                    "multistart: 1, workers: 1}\n")
    monkeypatch.setattr(real_arms, "FINE_GRIDS", "32")
    rows = real_arms.fine_grid(path)  # runs benchmarks/fine_grid.py in a child process
    # tests/reference/state_arcs: scipy shooting on the phase durations of the optimum's structure
    # (the one tests/test_arc_times.py refines), hand-written dynamics; its T is T*
    pr = load_problem(src)
    modes = [[1, -1], [1, -2], [1, 1], [-1, 1], [-1, 2], [-1, -1]]
    d, residual = state_arcs.solve_durations(planar_2r.make_model(), modes, pr.limits, pr.velocity_limits, pr.x0,
                                             pr.xf, [0.012, 0.184, 0.092, 0.006, 0.183, 0.027])
    assert residual <= 1e-10
    T_star = float(np.sum(d))
    # fine_grid.py prints a row per grid: the multi-start's (24), the finer grid (48), each of --grids
    assert [r["method"].split("N = ")[1].split(",")[0] for r in rows] == ["24", "48", "32"], json.dumps(rows)
    for r in rows:
        # each re-timed plan is verified within every limit (real_arms' criterion: excess <= 1e-6,
        # goal residual <= 1e-8), so no plan is shorter than T* (1e-9 for the reference's own
        # tolerance); and within 5 % of it: a 24-interval grid misplaces a junction by at most
        # one interval, T / 24 = 4 % of T
        assert r["feasible"], r
        assert T_star * (1 - 1e-9) <= r["T"] <= T_star * 1.05, (r, T_star)
