"""The same answer on any machine, and no solver output unless asked (issue 30, items 5 and 6).

Every solve is bounded by iteration counts; ``optimal.max_wall_time`` only stops a run, with a
failure that says so (util.wall). The references here are a second run of the same file on an
idle machine (the answers must agree to rounding, 1e-12 relative: nothing in them may depend on
how fast the machine is), the stage's own failure message, and for the output test the same
solve with the output asked for (which must then show it, so the silent run's empty capture is
not an accident of the task).
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import pipeline
from pipeline.optimal.direct import DirectOCP, initial_guesses
from pipeline.optimal.records import OptimalFailed
from pipeline.optimal.solve import TimeOptimal
from pipeline.util import quiet
from pipeline.util.parallel import Forked, fork_map
from pipeline.util.wall import OutOfWallTime
from tests.conftest import PROBLEMS, ROOT

# a 3R planar chain (benchmarks/robots.py PLANAR_3R as a YAML chain): Pinocchio's SLSQP refinement
CHAIN_3R = """
title: "3R planar chain, torque limits only"
source: "benchmarks/robots.py PLANAR_3R"
robot:
  model: chain
  chain:
    links:
      - {type: revolute, axis: z, origin: [0, 0, 0], mass: 2.0, com: [1.0, 0, 0], inertia: 0, name: q1}
      - {type: revolute, axis: z, origin: [1.0, 0, 0], mass: 1.5, com: [0.8, 0, 0], inertia: 0, name: q2}
      - {type: revolute, axis: z, origin: [0.8, 0, 0], mass: 0.5, com: [0.5, 0, 0], inertia: 0, name: q3}
    gravity: [0, -9.81, 0]
    ee: [0.5, 0, 0]
  torque_limits: [150, 80, 20]
task:
  start: {q: [0, 0, 0], qd: [0, 0, 0]}
  goal: {q: ["90 deg", "-45 deg", "45 deg"], qd: [0, 0, 0]}
stages:
  optimal: {}
config:
  report: {figures: false, html: false}
"""


def _exercise_08(goal: str | None = None, **optimal) -> dict:
    """Exercise 8's 2R (closed-form model: IPOPT directs, Newton / IPOPT refinement), optimal stage only."""
    doc = yaml.safe_load((PROBLEMS / "exercise_08.yaml").read_text())
    doc["stages"] = {"optimal": {}}
    doc.pop("chapter", None)
    doc["config"] = {"report": {"figures": False, "html": False}, "optimal": optimal}
    if goal is not None:
        doc["task"]["goal"]["q"] = [goal, 0]
    return doc


def _env(**extra: str) -> dict:
    """This checkout's package, solver output not asked for unless ``extra`` asks."""
    env = {k: v for k, v in os.environ.items() if k != quiet._ENV}
    return {**env, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", **extra}


def _run(files: list[Path], out: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline", "run", *map(str, files), "--out", str(out), "--no-index",
                           "--quiet"], capture_output=True, text=True, timeout=timeout, env=_env(), cwd=ROOT)


def _answers(out: Path, stem: str) -> dict:
    s = json.loads((out / stem / "summary.json").read_text())
    o = s["stages"]["optimal"]
    rows = [(r["guess"], r["status"], r.get("iterations"), r.get("T_direct"), r.get("T_refined"))
            for r in o["multistart"]]
    return {"answers": s["answers"], "T_star": o["T_star"], "verdict": o["verdict"], "status": o["status"],
            "pattern": o["pattern"], "rows": rows}


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def _close(a, b, path="") -> None:
    """a == b, floats to 1e-12 relative (the same computation: only rounding could differ)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        assert b == pytest.approx(a, rel=1e-12, abs=0.0), path
    else:
        assert a == b, path


def test_a_loaded_machine_gives_the_same_answers(tmp_path):
    files = [tmp_path / "ex08.yaml", tmp_path / "chain3r.yaml"]
    files[0].write_text(yaml.safe_dump(_exercise_08()))
    files[1].write_text(CHAIN_3R)
    tic = time.perf_counter()
    idle = _run(files, tmp_path / "idle")
    idle_s = time.perf_counter() - tic
    assert idle.returncode == 0, idle.stderr
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(min(cores + 1, 3))]
    try:
        tic = time.perf_counter()
        loaded = _run(files, tmp_path / "loaded", timeout=240)
        loaded_s = time.perf_counter() - tic
        spun = [_cpu_seconds(p.pid) for p in busy]
    finally:
        for p in busy:
            p.kill()
            p.wait()
    assert loaded.returncode == 0, loaded.stderr
    # the load was real: the busy processes ran beside the solve for more than a core-second in all.
    # (Their share depends on what else the machine runs; measured on 2 shared cores: 3 x 2.2 s of
    # CPU over a 15 s loaded run against 4.6 s idle, and 3 x 3.9 s over 39 s against 9.8 s at load 9.)
    assert sum(spun) > 1.0, (spun, loaded_s, idle_s)
    for stem in ("ex08", "chain3r"):
        a, b = _answers(tmp_path / "idle", stem), _answers(tmp_path / "loaded", stem)
        assert a["status"] == "ok" and a["verdict"] == "bang-bang, maximum principle verified"
        _close(a, b, stem)


def test_out_of_wall_time_fails_the_stage_and_says_so(tmp_path):
    # 1e-4 s cannot hold one IPOPT iteration of the direct OCP: the stage fails with the guard's
    # message (not "did not converge" from a start dropped for it, nor any coarser answer), exit 3
    f = tmp_path / "ex08.yaml"
    f.write_text(yaml.safe_dump(_exercise_08(max_wall_time=1e-4)))
    proc = _run([f], tmp_path / "out")
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    o = json.loads((tmp_path / "out" / "ex08" / "summary.json").read_text())["stages"]["optimal"]
    assert o["status"] == "failed"
    assert "direct OCP: out of wall time (optimal.max_wall_time = 0.0001 s)" in o["message"]


def test_the_direct_ocp_raises_at_its_guard_and_solves_without_it():
    p = pipeline.load(_exercise_08())
    label, T0, X, U = initial_guesses(p.robot, p.x0, p.xf, p.limits, 24, 1)[0]
    with pytest.raises(OutOfWallTime, match=r"the 24-interval direct OCP: out of wall time"):
        DirectOCP(p.robot, p.limits, N=24, M=1, tol=1e-6, max_iter=300, max_wall_time=1e-6).solve(p.x0, p.xf, T0, X, U)
    d = DirectOCP(p.robot, p.limits, N=24, M=1, tol=1e-6, max_iter=300).solve(p.x0, p.xf, T0, X, U)
    # results/exercise_08/summary.json (generated): the direct T of the first start
    assert d.success and d.T == pytest.approx(0.4006142451730145, rel=1e-6)


def test_a_childs_guard_is_raised_in_the_parent_not_recomputed():
    def out_of_time():
        raise OutOfWallTime(f"child {os.getpid()}")

    parent = os.getpid()
    with pytest.raises(OutOfWallTime, match=r"child (\d+)") as info:
        Forked(out_of_time).result()
    assert int(info.value.args[0].split()[1]) != parent  # raised by the child, not computed again here


def test_fork_map_raises_a_childs_guard_where_a_plain_failure_is_recomputed():
    parent = os.getpid()

    def guarded_in_child(x):  # the parent would compute every item without failing
        if os.getpid() != parent:
            raise OutOfWallTime(f"child {os.getpid()}")
        time.sleep(0.2)  # slow in the parent: the child gets items however late it starts
        return x

    with pytest.raises(OutOfWallTime, match=r"child \d+"):
        fork_map(guarded_in_child, range(8), 2)


def test_a_worker_past_its_timeout_stops_the_run_when_asked():
    parent = os.getpid()

    def slow_in_child(x):
        time.sleep(30 if os.getpid() != parent else 0.2)  # the child gets items however late it starts
        return x

    with pytest.raises(OutOfWallTime, match="worker"):
        fork_map(slow_in_child, range(8), 2, timeout=0.5, on_timeout=lambda: OutOfWallTime("a worker"))
    # without on_timeout the items are recomputed in the parent (the same values)
    assert fork_map(slow_in_child, range(8), 2, timeout=0.5) == list(range(8))


FLOOD = """
import sys, yaml, pipeline
from pipeline.optimal.records import OptimalFailed
from pipeline.optimal.solve import TimeOptimal
p = pipeline.load(yaml.safe_load(sys.stdin.read()))
s = TimeOptimal(p.robot, p.limits, p.x0, p.xf, p.config.optimal, p.config.simulate, cubic=False)
try:
    s.solve(p.q0, p.qf)
except OptimalFailed:
    pass
"""


def test_no_solver_output_reaches_the_terminal_unless_asked(capfd):
    # the 2R turned one full revolution: its refinement's line search steps outside the model's
    # domain (the issue's `refine:nlp_g failed: NaN detected` flood, 469 lines before the fix)
    doc = _exercise_08(goal="360 deg")
    p = pipeline.load(doc)
    s = TimeOptimal(p.robot, p.limits, p.x0, p.xf, p.config.optimal, p.config.simulate, cubic=False)
    try:
        s.solve(p.q0, p.qf)
    except OptimalFailed:
        pass  # the task's failure is another item of issue 30; its output is what is tested here
    out, err = capfd.readouterr()  # file-descriptor level: C++ writes included
    assert out == "" and err == ""
    # asked for, the same solve shows both CasADi's warnings and IPOPT's log
    shown = subprocess.run([sys.executable, "-c", FLOOD], input=yaml.safe_dump(doc), capture_output=True, text=True,
                           timeout=120, env=_env(**{quiet._ENV: "1"}), cwd=ROOT)
    assert shown.returncode == 0, shown.stderr[-2000:]
    assert "NaN detected" in shown.stdout + shown.stderr and "EXIT:" in shown.stdout


def test_solver_output_switch(monkeypatch):
    # by hand from util.quiet's docstring: silent by default, IPOPT's log level 5 when asked
    try:
        quiet.set_solver_output(True)
        assert quiet.nlpsol_options({"tol": 1e-6})["ipopt"] == {"print_level": 5, "sb": "yes", "tol": 1e-6}
        assert quiet.integrator_options() == {"show_eval_warnings": True, "disable_internal_warnings": False}
        quiet.set_solver_output(None)
        monkeypatch.delenv(quiet._ENV, raising=False)
        assert quiet.nlpsol_options({"tol": 1e-6}, expand=True) == {
            "print_time": False, "show_eval_warnings": False, "expand": True,
            "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-6}}
        assert quiet.integrator_options(abstol=1e-9) == {"show_eval_warnings": False, "disable_internal_warnings": True,
                                                         "abstol": 1e-9}
        monkeypatch.setenv(quiet._ENV, "yes")
        assert quiet.solver_output()
        monkeypatch.delenv(quiet._ENV)
        logger = logging.getLogger(quiet.LOGGER)
        monkeypatch.setattr(logger, "level", logging.INFO)
        assert not quiet.solver_output()  # INFO: not asked
        monkeypatch.setattr(logger, "level", logging.DEBUG)
        assert quiet.solver_output()
    finally:
        quiet.set_solver_output(None)


def test_verbose_asks_for_the_solvers_output_for_that_call_only(tmp_path, monkeypatch):
    # `pipeline run --verbose` turns the switch pipeline.util.quiet reads on for its own run (a
    # forked stage worker inherits it) and off again after it, so nothing leaks into later calls
    from pipeline import cli

    monkeypatch.delenv("PIPELINE_SOLVER_OUTPUT", raising=False)
    seen = []
    real = cli._run
    monkeypatch.setattr(cli, "_run", lambda args: seen.append(quiet.solver_output()) or real(args))
    assert cli.main(["run", "exercise_06", "--out", str(tmp_path), "-q", "--verbose", "--no-index"]) == 0
    assert cli.main(["run", "exercise_06", "--out", str(tmp_path / "b"), "-q", "--no-index"]) == 0
    assert seen == [True, False]
    assert not quiet.solver_output()
