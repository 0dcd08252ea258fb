"""pipeline sweep: samples independent of where they run, a degenerate sweep equal to the single
run, failures recorded, statistics equal to numpy's on samples.csv, a killed worker losing nothing.

Exercise 7 (1-DOF mass-spring, fast) carries a small sweep; every test uses 8-24 samples.
"""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import pipeline
from pipeline.spec.yaml_io import read_yaml
from pipeline.sweep import sweep, write_sweep
from pipeline.sweep.report import csv_text

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable


def ex7_doc(**sweep_section) -> dict:
    doc, _ = read_yaml(ROOT / "problems" / "exercise_07.yaml")
    doc["sweep"] = {"samples": 12, "seed": 3, "params": {"k": {"uniform": [0.9, 1.2]}, "m": {"normal": [1.0, 0.02]}},
                    "gains": {"ctc": {"omega": [10, 20]}}, "success": {"final_error_q": 0.01}, **sweep_section}
    return doc


def rows_of(text: str) -> list[dict]:
    return list(csv.DictReader(io.StringIO(text)))


@pytest.fixture(scope="module")
def serial():
    return sweep(pipeline.load(ex7_doc(), None), workers=1)


def test_schema_rejects_unknown_param_with_hint():
    doc = ex7_doc(params={"kk": {"uniform": [1, 2]}})
    with pytest.raises(pipeline.InputError, match=r"sweep\.params\.kk: not a parameter of the model, did you mean 'k'"):
        pipeline.load(doc)
    with pytest.raises(pipeline.InputError, match=r"sweep.params.k"):
        pipeline.load(ex7_doc(params={"k": {"uniform": [1, 2], "normal": [1, 0.1]}}))


def test_samples_drawn_once_with_pcg64(serial):
    # independent reference: the same Generator(PCG64(seed)) drawn by hand, in the file's order
    rng = np.random.Generator(np.random.PCG64(3))
    k, m = rng.uniform(0.9, 1.2, 12), rng.normal(1.0, 0.02, 12)
    got = {(r["sample"], r["gain_point"]): r for r in serial.rows}
    assert len(got) == 24  # 12 samples x 2 grid points
    for i in range(12):
        for g, omega in enumerate((10.0, 20.0)):
            r = got[(i, g)]
            assert (r["k"], r["m"], r["ctc.omega"]) == (k[i], m[i], omega)  # exact: same draws


def test_same_rows_in_process_localcluster_and_external_cluster(serial, tmp_path):
    """samples.csv identical for --workers 1, a 2-process LocalCluster, and a scheduler + worker
    started as separate processes on 127.0.0.1."""
    ref = csv_text(serial.rows)
    local = sweep(pipeline.load(ex7_doc()), workers=2, batch=3)
    assert csv_text(local.rows) == ref
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    procs = []
    try:
        procs.append(subprocess.Popen([PY, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                                       "--no-dashboard", "--scheduler-file", str(sched_file)], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 30
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        procs.append(subprocess.Popen([PY, "-m", "distributed.cli.dask_worker", "--scheduler-file", str(sched_file),
                                       "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(scheduler_file=str(sched_file), timeout=30) as c:
            c.wait_for_workers(1, timeout=30)
            addr = c.scheduler.address
        assert addr.startswith("tcp://127.0.0.1:")
        remote = sweep(pipeline.load(ex7_doc()), scheduler=addr, batch=5)
        assert csv_text(remote.rows) == ref
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_degenerate_sweep_equals_single_run_and_worst_file_reproduces(tmp_path):
    doc = ex7_doc(samples=3, params={"k": {"choice": [1.1]}}, gains={})
    res = sweep(doc, workers=1)
    single = dict(doc, perturbation={"params": {"k": 1.1}})
    del single["sweep"]
    ans = pipeline.run(single, stages=["optimal", "replay", "track"]).answers
    ans = {k: np.atleast_1d(v) for k, v in ans.items()}  # 1-DOF answers are scalars
    for r in res.rows:
        # the same stage code on the same plant: equal to the last bit (rtol = atol = 0)
        assert r["open_loop_final_error_q_1"] == ans["open_loop_final_error_q"][0]
        assert r["ctc_final_error_q_1"] == ans["ctc_final_error_q"][0]
        assert r["ctc_final_error_qd_1"] == ans["ctc_final_error_qd"][0]
        assert r["ctc_saturated_final_error_q_1"] == ans["ctc_saturated_final_error_q"][0]
        assert r["ctc_peak_torque_1"] == ans["ctc_peak_torque"][0]
    folder = write_sweep(res, tmp_path)
    worst = folder / "worst_0.yaml"
    wdoc, _ = read_yaml(worst)
    assert "sweep" not in wdoc and wdoc["perturbation"]["params"] == {"k": 1.1}
    again = pipeline.run(pipeline.load(worst), stages=["optimal", "replay", "track"]).answers
    assert np.atleast_1d(again["ctc_final_error_q"])[0] == ans["ctc_final_error_q"][0]  # exact: the file reproduces the sample


@pytest.mark.parametrize("stack", [1, 8])
def test_failing_samples_recorded_and_sweep_goes_on(monkeypatch, tmp_path, stack):
    """stack 1: every sample on its own; stack 8: a stack that fails is redone sample by sample,
    so only the failing sample fails."""
    from pipeline.sim import batch, runs, tracking
    from pipeline.spec.faults import SolverError
    from pipeline.sweep import execute

    real, real_batch = runs.simulate_law, batch.integrate_batch

    def flaky(plant, *args, **kw):
        if plant.params["m"] == 1.2:
            raise RuntimeError("simulated solver crash")
        return real(plant, *args, **kw)

    def flaky_batch(cl, y0, breaks, params, thetas, *args, **kw):
        if np.any(thetas == 1.2):
            raise SolverError("simulated stack failure")
        return real_batch(cl, y0, breaks, params, thetas, *args, **kw)

    # in process (--workers 1), so the patches apply: every single run (the replay, the kernel's
    # controller runs) goes through simulate_law, every stack through integrate_batch
    monkeypatch.setattr(tracking, "simulate_law", flaky)
    monkeypatch.setattr(execute, "simulate_law", flaky)
    monkeypatch.setattr(tracking, "integrate_batch", flaky_batch)
    doc = ex7_doc(samples=16, seed=5, params={"m": {"choice": [1.0, 1.2, -1.0]}}, gains={}, stack=stack)
    res = sweep(doc, workers=1)
    folder = write_sweep(res, tmp_path)
    rows = rows_of((folder / "samples.csv").read_text())
    assert len(rows) == 16
    ms = np.array([float(r["m"]) for r in rows])
    for r, m in zip(rows, ms):
        if m == 1.0:
            assert r["status"] == "ok" and r["reason"] == "" and float(r["ctc_final_error_q"]) >= 0
        elif m == 1.2:
            assert r["status"] == "failed" and "RuntimeError: simulated solver crash" in r["reason"]
        else:  # a negative mass never reaches the integrator
            assert r["status"] == "failed" and "must be > 0" in r["reason"]
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["failed"] == int(np.sum(ms != 1.0)) > 0
    assert 0 < np.sum(ms == 1.0) < 16


def test_outputs_and_statistics_match_numpy_on_the_csv(tmp_path):
    """The CLI's files: statistics recomputed with numpy from samples.csv, success rate counted,
    HTML escaped, nothing left of the temporary folder, exit 0."""
    doc = ex7_doc(samples=10)
    doc["title"] = "<script>alert(1)</script> sweep"
    src = tmp_path / "ex7s.yaml"
    src.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    cp = subprocess.run([PY, "-m", "pipeline", "sweep", str(src), "--out", str(out), "--workers", "1", "-q"],
                        env={**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}, capture_output=True,
                        text=True, timeout=120)
    assert cp.returncode == 0, cp.stderr
    assert cp.stdout == "" and cp.stderr == ""  # -q: silent
    folder = out / "ex7s" / "sweep"
    assert sorted(p.name for p in (out / "ex7s").iterdir()) == ["sweep"]
    rows = rows_of((folder / "samples.csv").read_text())
    s = json.loads((folder / "summary.json").read_text())
    assert s["samples"] == 10 and s["rows"] == 20 and s["failed"] == 0
    assert s["success_rate"] == sum(r["success"] == "true" for r in rows) / 20
    v = np.array([float(r["ctc_final_error_q"]) for r in rows])
    assert np.all(v == np.max(np.abs([[float(r["ctc_final_error_q_1"])] for r in rows]), axis=1))
    st = s["metrics"]["ctc_final_error_q"]
    # independent: numpy on the CSV's (exactly round-tripped) values; rtol 1e-15 for summation order
    np.testing.assert_allclose([st["mean"], st["p5"], st["p50"], st["p95"], st["max"]],
                               [v.mean(), *np.percentile(v, [5, 50, 95]), v.max()], rtol=1e-15, atol=0)
    assert "wall" not in json.dumps(s) and "samples_per_s" in json.loads((folder / "timing.json").read_text())
    html = (folder / "report.html").read_text()
    assert "<script>alert" not in html and "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert html.count("<svg") == 3 and (folder / "report.md").exists()
    assert len(list(folder.glob("worst_*.yaml"))) == 5
    # a later `pipeline run` of the same problem replaces its own files and keeps the sweep's
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    cp = subprocess.run([PY, "-m", "pipeline", "run", str(src), "--out", str(out), "-q", "--no-index"],
                        env={**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}, capture_output=True,
                        text=True, timeout=120)
    assert cp.returncode == 0, cp.stderr
    assert (out / "ex7s" / "summary.json").exists()
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before


def test_killed_worker_loses_no_sample(serial):
    """One process of a 2-worker LocalCluster SIGKILLed mid-sweep: dask reruns its tasks elsewhere."""
    killed = []

    def kill_one(client):
        pids = client.run(os.getpid)  # worker address -> pid of the worker process the cluster started
        addr = sorted(pids)[0]

        def later():  # kill the worker while the scheduler says it is running a task: mid-sweep
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and not client.processing().get(addr):
                time.sleep(0.005)
            os.kill(pids[addr], signal.SIGKILL)
            killed.append(pids[addr])

        threading.Thread(target=later, daemon=True).start()

    doc = ex7_doc()  # the serial fixture's 12 samples
    t0 = time.perf_counter()
    res = sweep(doc, workers=2, batch=1, on_cluster=kill_one)
    assert killed, f"the sweep ended in {time.perf_counter() - t0:.2f} s, before the kill"
    assert [(r["sample"], r["gain_point"]) for r in res.rows] == [(i, g) for i in range(12) for g in (0, 1)]
    assert all(r["status"] == "ok" for r in res.rows)
    assert csv_text(res.rows) == csv_text(serial.rows)  # and the same values as in process


def test_stacked_samples_equal_their_single_runs_within_the_tolerance():
    """Samples integrated as one stacked ODE (sweep.stack) against the same samples one by one
    (stack 1, each equal to `pipeline run` to the bit, test above): the stacked error control
    is per sample that of a single run (tolerances / sqrt(K)), so they agree to the integration
    error of the loop, here bounded by 1e-9 (rtol 1e-12 on a 1-DOF loop over ~1 s). In process:
    the worker count is the next test's."""
    one = sweep(pipeline.load(ex7_doc(samples=20, stack=1)), workers=1)
    stacked = sweep(pipeline.load(ex7_doc(samples=20, stack=8)), workers=1)
    assert [(r["sample"], r["gain_point"]) for r in one.rows] == [(r["sample"], r["gain_point"]) for r in stacked.rows]
    cols = [k for k in one.rows[0] if k.startswith(("open_loop_", "ctc_")) and not k.endswith("_ratio")]
    assert len(cols) >= 8
    for a, b in zip(one.rows, stacked.rows):
        assert a["status"] == b["status"] == "ok"
        for k in cols:
            assert abs(float(a[k]) - float(b[k])) <= 1e-9 + 1e-9 * abs(float(a[k])), k
    assert any(float(a[k]) != float(b[k]) for a, b in zip(one.rows, stacked.rows) for k in cols)  # really stacked


def test_stacked_values_do_not_depend_on_the_worker_count():
    """The stacks are fixed by the sample index, so 2 workers with other task sizes give the bits of one."""
    stacked = sweep(pipeline.load(ex7_doc(samples=20, stack=8)), workers=1)
    two = sweep(pipeline.load(ex7_doc(samples=20, stack=8)), workers=2, batch=3)  # tasks rounded to whole stacks
    assert csv_text(two.rows) == csv_text(stacked.rows)


@pytest.mark.parametrize("which", ["ex7", "ex8"])
def test_lean_evaluation_equals_the_stages_to_the_bit(which):
    """The sweep's lean path (execute.evaluate_lean) gives the full stages' metrics exactly."""
    from pipeline.sweep.execute import evaluate, evaluate_lean, prepared, worker_document

    if which == "ex7":
        problem = pipeline.load(ex7_doc())
        samples = [{"k": 0.95, "m": 1.01}, {"k": 1.17, "m": 0.98}, {"k": 1.1, "m": 1.0}]
        points = [{}, {"ctc": {"omega": 10.0}}]
    else:
        doc, _ = read_yaml(ROOT / "problems" / "exercise_08.yaml")
        tr = doc["stages"]["track"]
        tr["controllers"] = [c for c in tr["controllers"] if c["law"] != "qp"]
        doc["sweep"] = {"samples": 2, "seed": 1, "params": {"m1": {"uniform": [0.9, 1.1]}}}
        problem = pipeline.load(doc)
        samples = [{"m1": 0.93, "m2": 1.04}, {"m1": 1.1, "m2": 1.1}]
        points = [{}]
    from pipeline.sim.casadi_backend import set_jit

    text = json.dumps(worker_document(problem), sort_keys=True)
    wp, plan = prepared(text, problem.id)
    for s in samples:
        shared: dict = {}
        for pt in points:
            full = evaluate(wp, plan, s, pt)
            lean = evaluate_lean(wp, plan, s, pt, shared)
            assert lean[0] == full[0] == "ok" and lean[2] == full[2]  # dict equality: every float to the bit
            old = set_jit(True)  # what run_batch does in the workers: C-compiled right-hand sides
            try:
                jit = evaluate_lean(wp, plan, s, pt)
            finally:
                set_jit(old)
            assert jit[2] == full[2]


def test_peak_of_a_saturated_run_needs_no_refinement_at_the_limit():
    """peak_abs_torque(traj, bound): the same peaks to the bit as the full refinement."""
    from pipeline.control.laws import law_of
    from pipeline.sim.runs import run_law
    from pipeline.sim.trajectory import peak_abs_torque

    doc, _ = read_yaml(ROOT / "problems" / "exercise_08.yaml")
    problem = pipeline.load(doc)
    plan = pipeline.run(problem, stages=["optimal"]).stages["optimal"].plan
    c = next(c for c in problem.spec.stages.track.controllers if c.saturate)
    for m in (1.1, 0.9):
        plant = problem.robot.with_params(m1=m, m2=m)
        traj = run_law(plant, problem.robot, plan, law_of(c, 2, problem.limits), x0=problem.x0,
                       sim=problem.config.simulate)
        full, fast = peak_abs_torque(traj), peak_abs_torque(traj, problem.limits)
        assert np.array_equal(full, fast) and np.all(full <= problem.limits)


def test_shipped_sweep_file_runs_as_the_readme_says(tmp_path):
    """`pipeline sweep exercise_08_sweep` (README): the shipped sweep, 8 samples, in process.
    Sample 0's ctc run against the stage's own run of the same plant: within 1e-9 rad (stacked
    integration, rtol 1e-12), and the success rate equal to a count of the rows' own errors."""
    cp = subprocess.run([PY, "-m", "pipeline", "sweep", "exercise_08_sweep", "--samples", "8", "--workers", "1",
                         "--out", str(tmp_path), "-q"], capture_output=True, text=True, timeout=600)
    assert cp.returncode == 0, cp.stderr
    folder = tmp_path / "exercise_08_sweep" / "sweep"
    rows = rows_of((folder / "samples.csv").read_text())
    assert len(rows) == 24 and all(r["status"] == "ok" for r in rows)  # 8 samples x 3 gain points
    ok = [max(abs(float(r[f"{c}_final_error_q_{i}"])) for c in ("ctc", "ctc_saturated") for i in (1, 2)) <= 0.05
          for r in rows]
    assert json.loads((folder / "summary.json").read_text())["success_rate"] == sum(ok) / len(ok)
    r0 = rows[0]
    doc, _ = read_yaml(ROOT / "problems" / "exercise_08_sweep.yaml")
    del doc["sweep"]
    doc["perturbation"] = {"params": {"m1": float(r0["m1"]), "m2": float(r0["m2"])}}
    ans = pipeline.run(doc, stages=["optimal", "track"]).answers
    for i in (1, 2):
        assert abs(float(r0[f"ctc_final_error_q_{i}"]) - ans["ctc_final_error_q"][i - 1]) <= 1e-9


def test_urdf_payload_sweep_runs_each_sample_like_pipeline_run(monkeypatch):
    """A URDF arm (no parametric model: a loop per sample) sweeps its payload on the per-sample
    path, without compiling a loop that serves one run (a 6-joint loop took minutes in gcc), and
    a sample's metrics equal `pipeline run` of that plant to the bit (the same stage code)."""
    from pipeline.sim import casadi_backend

    def no_compile(rhs):
        raise AssertionError("a per-sample loop was compiled")

    monkeypatch.setattr(casadi_backend, "_jitted_ode", no_compile)
    doc, _ = read_yaml(ROOT / "problems" / "ur5_pick_place.yaml")
    doc["stages"]["optimal"].pop("margin_tradeoff", None)
    doc["stages"]["track"]["controllers"] = [c for c in doc["stages"]["track"]["controllers"] if c["name"] == "ctc"]
    doc["sweep"] = {"samples": 1, "seed": 2, "params": {"payload": {"uniform": [1.0, 3.0]}},
                    "success": {"final_error_q": 0.05}}
    res = sweep(pipeline.load(doc), workers=1)
    (row,) = res.rows
    assert row["status"] == "ok", row["reason"]
    single = dict(doc, perturbation={"params": {"payload": row["payload"]}})
    del single["sweep"]
    ans = pipeline.run(single, stages=["optimal", "track"]).answers
    assert [row[f"ctc_final_error_q_{i}"] for i in range(1, 7)] == list(ans["ctc_final_error_q"])


def test_ctrl_c_caught_by_casadi_is_raised_again_not_a_failed_sample(monkeypatch):
    """CasADi turns a KeyboardInterrupt raised in its right-hand side into a RuntimeError; with a
    signal pending, the stacked integration raises the interrupt again instead of a SolverError
    (which the sweep would record as a failed sample and go on, as it did)."""
    from pipeline.sim import batch
    from pipeline.sim.settings import Integration
    from pipeline.util import interrupt

    def crashing(*args):
        def call(*a):
            raise RuntimeError("rhs failed: KeyboardInterrupt")
        return call

    monkeypatch.setattr(batch, "_piece_fn", crashing)
    monkeypatch.setattr(interrupt, "_pending", signal.SIGINT)
    cl = type("Loop", (), {"rhs": None, "outputs": None, "n": 1})()
    with pytest.raises(KeyboardInterrupt):
        batch._step(cl, np.zeros((2, 2)), (np.zeros(2), np.ones(2)), np.zeros((2, 1)), 1, Integration(1e-8, 1e-9))
    monkeypatch.setattr(interrupt, "_pending", None)  # no signal: a solver failure, as before
    from pipeline.spec.faults import SolverError
    with pytest.raises(SolverError):
        batch._step(cl, np.zeros((2, 2)), (np.zeros(2), np.ones(2)), np.zeros((2, 1)), 1, Integration(1e-8, 1e-9))


def test_a_hang_guard_stops_the_sweep_instead_of_failing_a_sample():
    # a simulation past simulate.max_wall_time must not become a failed sample (that would make the
    # success rate depend on the machine's speed): _guarded re-raises it; any other error is a sample's
    from pipeline.spec.faults import SolverError
    from pipeline.sweep.execute import _guarded
    from pipeline.util.wall import OutOfWallTime

    def slow():
        raise OutOfWallTime("sample 3: out of wall time (simulate.max_wall_time = 1 s)")

    def broken():
        raise SolverError("integrator diverged")

    with pytest.raises(OutOfWallTime):
        _guarded(slow, failed=True)
    status, message, _ = _guarded(broken, failed=True)
    assert status == "failed" and "integrator diverged" in message
