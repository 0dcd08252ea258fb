"""``stages.replay.engine`` / ``stages.track.engine: mujoco``: the stages on MuJoCo's model of the
plant, through the same kernel (pipeline.sim.runs.simulate_law), against the default engine.

The problem: the 2R arm of exercise 8 written as a YAML chain (point masses at the link ends,
masses +10 %), a rest-to-rest cubic of 0.5 s, the open-loop replay and three controllers
(computed torque, PID, computed torque sampled at 500 Hz), a settle window of 0.1 s.

Tolerance, from the step: MuJoCo holds each step's torque at its midpoint, so a torque that
varies within a step (the cubic's feedforward, a continuous feedback law) is integrated with a
global error O(h^2) (tests/test_mujoco.py measures the order), a torque held between samples
with RK4's O(h^4). The error at h is estimated by Richardson from the same problem at h / 2:
error(h) ~ 4/3 |a(h) - a(h/2)| for O(h^2); the bound allowed is twice that plus the default
engine's own error (CVODES at rtol 1e-12: 1e-9 allowed).
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

import pipeline
from pipeline.cli import main
from pipeline.spec.faults import InputError

ROOT = Path(__file__).resolve().parent.parent
H = 2e-4  # s: MuJoCo's step here (the default 1e-4 halves it again; 2e-4 keeps the test short)

CHAIN_2R = {
    "title": "2R chain, cubic", "source": "tests/test_engine_stages.py",
    "robot": {"model": "chain", "torque_limits": [100, 100], "chain": {
        "links": [{"type": "revolute", "axis": "z", "mass": 1.0, "com": [1, 0, 0], "inertia": 0, "name": "theta1"},
                  {"type": "revolute", "axis": "z", "origin": [1, 0, 0], "mass": 1.0, "com": [1, 0, 0], "inertia": 0,
                   "name": "theta2"}],
        "gravity": [0, -9.81, 0], "ee": [1, 0, 0]}},
    "task": {"start": {"q": [0, 0], "qd": [0, 0]}, "goal": {"q": ["90 deg", 0], "qd": [0, 0]}},
    "perturbation": {"params": {"mass_scale": 1.1}},
    "stages": {"reference": {"kind": "cubic", "duration": 0.5},
               "replay": {"settle": 0.1},
               "track": {"settle": 0.1, "controllers": [
                   {"name": "ctc", "law": "ctc", "omega": 20, "xi": 1},
                   {"name": "pid", "law": "pid", "kP": 400, "kD": 40, "kI": 1000},
                   {"name": "digital", "law": "ctc", "omega": 20, "xi": 1, "rate": 500}]}},
}
KEYS = [f"{run}_{k}" for run in ("open_loop", "ctc", "pid", "digital")
        for k in ("final_error_q", "final_error_qd", "settled_error_q")]


def _doc(engine: str, max_step: float | None = None) -> dict:
    doc = copy.deepcopy(CHAIN_2R)
    for stage in ("replay", "track"):
        doc["stages"][stage]["engine"] = engine
        if max_step is not None:
            doc["stages"][stage]["mujoco"] = {"max_step": max_step, "integrator": "RK4"}
    return doc


@pytest.fixture(scope="module")
def runs():
    return {"default": pipeline.run(_doc("default")), "h": pipeline.run(_doc("mujoco", H)),
            "h/2": pipeline.run(_doc("mujoco", H / 2))}


def test_mujoco_answers_match_the_default_engine_within_the_step_error(runs):
    d, a, b = (runs[k].answers for k in ("default", "h", "h/2"))
    for k in KEYS:
        x, x2, ref = (np.asarray(v[k], float) for v in (a, b, d))
        bound = 2 * (4 / 3) * np.abs(x - x2) + 1e-9
        assert np.all(np.abs(x - ref) <= bound), (k, x - ref, bound)
        # and the engines agree in absolute terms: (omega h)^2 = 1.6e-5 relative to errors <= 0.1 rad
        np.testing.assert_allclose(x, ref, rtol=0, atol=2e-6, err_msg=k)
    # the runs differ from the plan (the plant is perturbed), so the agreement is not a trivial one
    assert np.max(np.abs(d["open_loop_final_error_q"])) > 1e-2


def test_mujoco_converges_at_second_order_on_a_continuous_law(runs):
    # reference: the midpoint hold's O(h^2) (module docstring): a third run at h / 4 makes the
    # successive differences fall 4x for computed torque's error at T
    c = pipeline.run(_doc("mujoco", H / 4)).answers
    a, b = (runs[k].answers for k in ("h", "h/2"))
    d1 = np.max(np.abs(np.subtract(a["ctc_final_error_q"], b["ctc_final_error_q"])))
    d2 = np.max(np.abs(np.subtract(b["ctc_final_error_q"], c["ctc_final_error_q"])))
    assert 1.6 < np.log2(d1 / d2) < 2.4


def test_summary_and_report_name_the_engine_of_each_run(runs):
    r = runs["h"]
    rep, tr = r.stages["replay"], r.stages["track"]
    assert rep.summary["engine"] == {"engine": "mujoco", "integrator": "RK4", "timestep": H,
                                     "description": rep.summary["engine"]["description"]}
    assert "RK4, steps <= 0.0002 s landing on every break" in rep.summary["engine"]["description"]
    for name in ("ctc", "pid", "digital"):
        assert tr.summary[name]["engine"]["engine"] == "mujoco" and tr.summary[name]["engine"]["timestep"] == H
    assert [row[:2] for row in tr.tables["engine"][1]] == [["ctc", "mujoco"], ["pid", "mujoco"], ["digital", "mujoco"]]
    # default engine: CVODES for the compiled laws, the fixed-step DOP853 path for the sampled one
    dflt = runs["default"].stages["track"].summary
    assert [dflt[k]["engine"]["engine"] for k in ("ctc", "pid", "digital")] == ["casadi", "casadi", "scipy"]
    assert runs["default"].stages["replay"].summary["engine"]["timestep"] == "adaptive"
    assert "engine_check" not in runs["default"].stages["replay"].summary


def test_mujoco_replay_states_what_the_integrator_explains(runs):
    # reference: the check's numbers recomputed from the runs themselves: the MuJoCo replay at H,
    # the same problem at H / 2 (its own run) and the default engine's replay
    r, half, dflt = runs["h"], runs["h/2"], runs["default"]
    check = r.stages["replay"].summary["engine_check"]
    final = {k: np.concatenate(v.stages["replay"].trajectories["open_loop"].final()) for k, v in runs.items()}
    goal = np.concatenate([r.problem.qf, r.problem.qdf])
    assert check["goal_error_inf"] == pytest.approx(np.max(np.abs(final["h"] - goal)), rel=1e-12)
    assert check["half_step_difference_inf"] == pytest.approx(np.max(np.abs(final["h"] - final["h/2"])), rel=1e-9)
    assert check["engine_difference_inf"] == pytest.approx(np.max(np.abs(final["h"] - final["default"])), rel=1e-9)
    assert check["engine_difference_inf"] <= check["bound_inf"]
    rows = dict((row[0], row[1]) for row in r.stages["replay"].tables["engine"][1])
    assert rows["engine"] == "mujoco"
    assert rows["goal error |x(T) - x_goal| (MuJoCo)"] == f"{check['goal_error_inf']:.3e}"
    assert rows["MuJoCo - default engine at T"].startswith(f"{check['engine_difference_inf']:.3e}: within")
    del half, dflt


def test_textbook_model_with_engine_mujoco_is_refused_at_load_time(tmp_path, capsys):
    text = (ROOT / "problems" / "exercise_08.yaml").read_text()
    f = tmp_path / "ex8_mujoco.yaml"
    f.write_text(text.replace("replay: {plant: perturbed}", "replay: {plant: perturbed, engine: mujoco}"))
    out = tmp_path / "out"
    code = main(["run", str(f), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists() and "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines == [f"{f}: stages.replay.engine: engine mujoco needs a URDF or chain robot; 'planar_2r' is a "
                     "closed-form textbook model (use the default engine)"]


@pytest.mark.parametrize("change, key, message", [
    ({"mujoco": {"max_step": 1e-4}}, "stages.track", "'mujoco' settings need engine: mujoco"),
    ({"engine": "mujoco", "mujoco": {"max_step": 0.5}}, r"stages.track.mujoco.max_step", "must be <= 0.01"),
    ({"engine": "mujoco", "mujoco": {"integrator": "rk4"}}, r"stages.track.mujoco.integrator", "input should be 'RK4'"),
    ({"engine": "bullet"}, "stages.track.engine", "input should be 'default' or 'mujoco'"),
])
def test_engine_settings_are_validated(change, key, message):
    doc = copy.deepcopy(CHAIN_2R)
    doc["stages"]["track"].update(change)
    with pytest.raises(InputError) as exc:
        pipeline.load(doc)
    assert f"{key}: {message}" in str(exc.value), str(exc.value)


def test_shipped_ur5_plan_replayed_on_nominal_mujoco_reaches_the_goal_within_what_the_integrators_explain():
    # reference: the default engine's replay of the same plan (CVODES) and the goal of the task;
    # the bound is the stage's own (Richardson on MuJoCo's step, the default engine against 10x
    # tighter tolerances), each of its terms recomputed here from the check's parts
    doc = pipeline.load("ur5_pick_place").spec.model_dump()
    doc["stages"]["replay"] = {"plant": "nominal", "engine": "mujoco", "settle": 0}
    doc["stages"]["optimal"].update(cubic=False, baselines=[], margin_tradeoff=None)
    doc["stages"]["track"] = None
    run = pipeline.run(doc)
    c = run.stages["replay"].summary["engine_check"]
    assert c["bound_inf"] == pytest.approx(2 * 4 / 3 * c["half_step_difference_inf"]
                                           + 2 * c["default_engine_tolerance_difference_inf"] + 1e-12, rel=1e-12)
    assert c["engine_difference_inf"] <= c["bound_inf"]
    assert c["goal_error_inf"] <= c["default_engine_goal_error_inf"] + c["bound_inf"]
    assert c["goal_error_inf"] < 1e-9  # rad, rad/s: the plan reaches its goal on MuJoCo (5e-11 measured)
    assert "open_loop_settled_error_q" not in run.answers  # settle: 0
