"""The seeded task corpus (benchmarks/corpus.py): the same tasks from the same seed, every task a
valid problem, and the kinds of task issue 30 names are drawn (checked on the drawn numbers, with
holding torques and limits recomputed here from the closed forms or the loaded model)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import pipeline

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import corpus  # noqa: E402

G = 9.81
PER_CLASS, ARM_TASKS = 40, 25  # the committed corpus: 5 x 40 closed-form + 4 x 25 arm tasks


@pytest.fixture(scope="module")
def tasks():
    return corpus.corpus(seed=0, per_class=PER_CLASS, arm_tasks=ARM_TASKS)


@pytest.fixture(scope="module")
def loaded(tasks):
    return {t["id"]: pipeline.load(t["doc"]) for t in tasks}  # raises InputError naming the key otherwise


def _moves_deg(t) -> np.ndarray:
    task = t["doc"]["task"]
    return np.abs(np.degrees(np.subtract(task["goal"]["q"], task["start"]["q"])))


def test_the_seed_fixes_the_tasks_and_a_class_does_not_move_the_others(tasks):
    assert corpus.corpus(seed=0, per_class=PER_CLASS, arm_tasks=ARM_TASKS) == tasks
    assert corpus.corpus(seed=1, per_class=PER_CLASS, arm_tasks=ARM_TASKS) != tasks
    # one generator per class: the arm classes leave the closed-form classes' tasks as they were,
    # and a smaller count draws the first tasks of the larger one
    closed = [t for t in tasks if t["class"] not in corpus.ARMS]
    assert [t for t in corpus.corpus(seed=0, per_class=PER_CLASS) if t["class"] not in corpus.ARMS] == closed
    assert all(t in tasks for t in corpus.corpus(seed=0, per_class=8, arm_tasks=3))


def test_the_corpus_has_300_tasks_over_nine_classes(tasks):
    count = {c: sum(t["class"] == c for t in tasks) for c in corpus.CLASSES}
    assert len(tasks) >= 300 and len({t["id"] for t in tasks}) == len(tasks)
    assert set(count) == {"pendulum", "inverted_pendulum", "mass_spring_damper", "planar_2r", "planar_pr",
                          "chain_3r", "chain_7r", "ur5", "panda"}
    assert all(count[c] >= 20 for c in corpus.ARMS)


def test_every_task_loads_with_the_joints_of_its_class(tasks, loaded):
    nq = {"pendulum": 1, "inverted_pendulum": 1, "mass_spring_damper": 1, "planar_2r": 2, "planar_pr": 2,
          "chain_3r": 3, "chain_7r": 7, "ur5": 6, "panda": 7}
    for t in tasks:
        assert loaded[t["id"]].robot.nq == nq[t["class"]], t["id"]


def test_small_moves_and_goals_beyond_one_and_two_turns(tasks):
    closed = [_moves_deg(t).max() for t in tasks if t["class"] not in corpus.ARMS]
    arms = [_moves_deg(t) for t in tasks if t["class"] in corpus.ARMS]
    for moves in (np.array(closed), np.array([m.max() for m in arms])):
        assert np.any((moves >= 0.5) & (moves <= 5.0))      # a move of a few degrees (every joint)
        assert np.any((moves > 360) & (moves < 720))        # beyond one full turn
    assert np.any(np.array(closed) > 720) and any(m.max() > 720 for m in arms)  # beyond two
    ur5 = [_moves_deg(t).max() for t in tasks if t["class"] == "ur5"]
    assert max(ur5) > 360  # the UR5's +-2 pi joints turn once within their limits


def test_limits_0_2_to_5_percent_above_holding(tasks, loaded):
    margins = []
    for t in tasks:
        r = t["doc"]["robot"]
        if t["class"] == "pendulum":  # the largest holding torque: m g l (horizontal)
            margins.append(r["torque_limits"][0] / (r["params"]["m"] * G * r["params"]["l"]))
        elif t["class"] == "planar_2r":  # both links stretched horizontally
            pr = r["params"]
            h1 = (pr["m1"] + pr["m2"]) * G * pr["l1"] + pr["m2"] * G * pr["l2"]
            margins.append(r["torque_limits"][0] / h1)
    assert np.any((np.array(margins) >= 1.002) & (np.array(margins) <= 1.05))
    tight = 0
    for t in tasks:  # chains: limits above the holding torque along the straight path (a slow move is feasible)
        if t["class"] in ("chain_3r", "chain_7r"):
            p = loaded[t["id"]]
            hold = np.max([np.abs(p.robot.G(p.q0 + s * (p.qf - p.q0))) for s in np.linspace(0, 1, 41)], axis=0)
            assert np.all(p.limits >= hold * (1 + 1e-3)), t["id"]
            big = hold > 0.5 * hold.max()
            tight += bool(np.any(p.limits[big] <= 1.05 * hold[big]))
    assert tight >= 3


def test_moving_starts_and_goals_payloads_and_both_kinds_of_limits(tasks, loaded):
    start = sum(any(v != 0 for v in t["doc"]["task"]["start"]["qd"]) for t in tasks)
    goal = sum(any(v != 0 for v in t["doc"]["task"]["goal"]["qd"]) for t in tasks)
    assert start > 0 and goal > 0
    for cls in corpus.ARMS:
        of = [t for t in tasks if t["class"] == cls]
        assert any(t["doc"]["robot"].get("params", {}).get("payload", 0) > 0 for t in of), cls
        limited = [corpus.within_state_limits(t) for t in of]
        assert any(limited) and not all(limited), cls
        for t in of:  # torque-only: the optimal stage is told so; within limits: the loader has them
            p = loaded[t["id"]]
            if corpus.within_state_limits(t):
                assert p.velocity_limits is not None and p.position_limits is not None
                assert np.all(np.abs(p.qd0) <= p.velocity_limits) and np.all(np.abs(p.qdf) <= p.velocity_limits)
            else:
                assert t["doc"]["stages"]["optimal"]["state_limits"] is False
    # the payload is in the nominal model: the UR5's holding torque grows with it
    ur5 = [t for t in tasks if t["class"] == "ur5" and t["doc"]["robot"]["params"].get("payload", 0) > 0][0]
    p = loaded[ur5["id"]]
    bare = pipeline.load({**ur5["doc"], "robot": corpus.URDFS["ur5"]})
    assert not np.allclose(p.robot.G(p.q0), bare.robot.G(p.q0), rtol=1e-3)


def test_goals_near_a_position_limit(tasks, loaded):
    near = {c: 0 for c in corpus.ARMS}
    for t in tasks:
        if t["class"] in corpus.ARMS and corpus.within_state_limits(t):
            p = loaded[t["id"]]
            lo, hi = p.position_limits[:, 0], p.position_limits[:, 1]
            assert np.all((lo <= p.qf) & (p.qf <= hi)) and np.all((lo <= p.q0) & (p.q0 <= hi)), t["id"]
            gap = np.minimum(p.qf - lo, hi - p.qf)
            # within 3 % of the URDF's joint range, or 0.03 rad of a chain's drawn limit
            near[t["class"]] += bool(np.any(gap <= (0.03 * (hi - lo) if t["class"] in ("ur5", "panda") else 0.03)))
    assert all(v > 0 for v in near.values()), near


def test_the_summary_has_the_issue_s_keys_and_fractions_by_hand():
    rows = [{"id": "a", "class": "pendulum", "status": "ok", "certified": True, "feasible_plan": True, "T": 1.01,
             "stage_s": 0.5},
            {"id": "b", "class": "pendulum", "status": "warning", "certified": False, "feasible_plan": True,
             "T": 2.0, "stage_s": 1.5, "gap_estimate": 0.0},
            # uncertified, 0.05 s above the reference against an estimate of 0.01 s (+ 1e-3 error): not covered
            {"id": "f", "class": "inverted_pendulum", "status": "warning", "certified": False, "feasible_plan": True,
             "T": 1.5, "gap_estimate": 0.01},
            {"id": "g", "class": "inverted_pendulum", "status": "warning", "certified": False, "feasible_plan": True,
             "T": 1.0},  # no estimate stated (a state-limited stage): not counted
            {"id": "c", "class": "pendulum", "status": "failed", "feasible_plan": False, "stage_s": 2.5},
            {"id": "d", "class": "pendulum", "status": "ok", "certified": True, "feasible_plan": True, "T": 3.0,
             "stage_s": 3.5}]
    refs = {"a": {"T_ref": 1.0, "T_ref_error": 1e-3}, "b": {"T_ref": 2.0, "T_ref_error": 1e-3},
            "d": {"T_ref": 3.3, "T_ref_error": 1e-3},  # d: T below the reference by more than its error
            "f": {"T_ref": 1.45, "T_ref_error": 1e-3}, "g": {"T_ref": 1.0, "T_ref_error": 1e-3}}
    classes, counts, timing = corpus.summarize(rows, refs)
    c = classes["pendulum"]
    assert list(c) == ["tasks", "feasible_plan", "status_ok", "certified", "T_excess_median", "T_excess_p95",
                       "T_excess_max", "stage_s_median", "stage_s_p95", "gap_estimate_covers"]
    # b: 2.0 - 2.0 = 0 <= 0.0 + 1e-3, the only uncertified pendulum task with an estimate
    assert c["gap_estimate_covers"] == 1.0 and counts["pendulum"]["gap_estimated"] == 1
    assert classes["inverted_pendulum"]["gap_estimate_covers"] == 0.0  # f: 0.05 > 0.01 + 1e-3; g not counted
    assert counts["inverted_pendulum"]["gap_estimated"] == 1
    assert c["tasks"] == 4 and c["feasible_plan"] == 0.75 and c["status_ok"] == 0.5 and c["certified"] == 0.5
    ex = sorted([0.01, 0.0, (3.0 - 3.3) / 3.3])  # (T - T_ref) / T_ref of a, b, d
    assert c["T_excess_median"] == pytest.approx(ex[1], abs=1e-15)
    assert c["T_excess_max"] == pytest.approx(0.01, abs=1e-15)
    assert c["T_excess_p95"] == pytest.approx(ex[1] + 0.9 * (ex[2] - ex[1]), abs=1e-15)  # linear, rank 1.9 of 0..2
    assert c["stage_s_median"] is None and c["stage_s_p95"] is None  # wall times: not in committed results
    assert counts["pendulum"]["with_reference"] == 3 and counts["pendulum"]["T_below_reference"] == 1
    assert timing["pendulum"]["stage_s_median"] == pytest.approx(2.0, abs=1e-12)  # of 0.5, 1.5, 2.5, 3.5


def test_references_resume_skip_stored_tasks_and_store_each_one_as_it_ends(tmp_path, monkeypatch):
    tasks = corpus.corpus(seed=0, per_class=2, arm_tasks=1)
    path = tmp_path / "refs.json"
    corpus.write_refs(path, 0, {"pendulum-000": {"id": "pendulum-000", "T_ref": 1.0}})
    seen, stored_at_each = [], []

    def fake(fn, todo, workers, label, scheduler=None, on_result=None):
        for t in todo:  # the order run_references submits them in
            seen.append(t["id"])
            on_result({"id": t["id"], "method": "fake", "T_ref": 2.0})
            stored_at_each.append(len(corpus.load_refs(path)))
        return []

    monkeypatch.setattr(corpus, "on_dask", fake)
    refs = corpus.run_references(tasks, path, 0)
    assert "pendulum-000" not in seen and refs["pendulum-000"]["T_ref"] == 1.0  # kept, not recomputed
    assert len(seen) == len(tasks) - 1
    assert stored_at_each == list(range(2, len(tasks) + 1))  # the file holds every finished task
    rank = [corpus.COST.index(i.rsplit("-", 1)[0]) for i in seen]
    assert rank == sorted(rank)  # cheapest classes first
    seen.clear()
    corpus.run_references(tasks, path, 0)
    assert seen == []  # a second call has nothing left to do


def test_the_tasks_run_on_an_existing_dask_cluster_given_by_its_address():
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster:
        got = corpus.on_dask(_square, [{"id": f"t{i}", "x": i} for i in range(4)], 1, "test",
                             scheduler=cluster.scheduler_address)
    assert [r["y"] for r in got] == [0, 1, 4, 9]


def _square(task: dict) -> dict:
    return {"id": task["id"], "y": task["x"] ** 2}


def test_a_stopped_run_resumes_from_the_rows_measured_at_the_same_commit(tmp_path, monkeypatch):
    tasks = corpus.corpus(seed=0, per_class=2, arm_tasks=0)[:4]
    measured = []

    def fake(fn, todo, workers, label, scheduler=None, on_result=None, stop_after=None):
        for k, t in enumerate(todo):
            if stop_after is not None and k == stop_after:
                raise KeyboardInterrupt  # the run stopped here (Ctrl-C, a killed job)
            measured.append(t["id"])
            on_result({"id": t["id"], "class": t["class"], "status": "ok"})
        return []

    monkeypatch.setattr(corpus, "on_dask", lambda *a, **k: fake(*a, **k, stop_after=2))
    with pytest.raises(KeyboardInterrupt):
        corpus.measure_all(tasks, tmp_path, 0, "abc1234", 1)
    assert measured == [t["id"] for t in tasks[:2]]
    monkeypatch.setattr(corpus, "on_dask", fake)
    rows = corpus.measure_all(tasks, tmp_path, 0, "abc1234", 1)
    assert measured == [t["id"] for t in tasks]  # the two stored ones were not measured again
    assert [r["id"] for r in rows] == sorted(t["id"] for t in tasks)
    assert all(r["commit"] == "abc1234" for r in rows)
    measured.clear()
    corpus.measure_all(tasks, tmp_path, 0, "def5678", 1)  # another commit: its rows are not this code's answers
    assert measured == [t["id"] for t in tasks]
    measured.clear()
    corpus.measure_all(tasks, tmp_path, 0, "def5678+changes", 1)  # uncommitted code: never resumed
    assert measured == [t["id"] for t in tasks]
