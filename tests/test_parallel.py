"""Forked multi-start: the answer never depends on the number of workers, and a failing
worker's items are recomputed in the parent."""

from __future__ import annotations

import os

import numpy as np
import pytest

from pipeline.stages.inputs import StageInputs
from pipeline.util.parallel import available_workers, fork_map
from tests.conftest import PROBLEMS


def _square(x):
    return x * x


def test_fork_map_equals_map_in_order():
    items = list(range(13))
    assert fork_map(_square, items, 2) == [x * x for x in items]
    assert fork_map(_square, items, 1) == [x * x for x in items]
    assert fork_map(_square, [], 2) == []


def test_results_come_from_both_processes():
    pids = fork_map(lambda _: (__import__("time").sleep(0.02), os.getpid())[1], range(8), 2)
    assert len(set(pids)) == 2 and os.getpid() in pids


def test_a_failing_child_is_recomputed_in_the_parent():
    parent = os.getpid()

    def flaky(x):  # fails in any forked child, works in the parent
        if os.getpid() != parent:
            raise RuntimeError("child failure")
        return x + 1

    assert fork_map(flaky, range(6), 2) == [1, 2, 3, 4, 5, 6]


def test_an_exception_in_the_parent_propagates():
    def bad(x):
        raise ValueError("bad item")

    with pytest.raises(ValueError, match="bad item"):
        fork_map(bad, range(4), 2)


def test_available_workers():
    assert available_workers(1) == 1
    assert available_workers(3) == 3
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    assert available_workers("auto") == usable  # the cores this process may run on


def test_optimal_stage_is_the_same_serial_and_forked():
    from pipeline.loading import load_problem
    from pipeline.stages import optimal

    pr = load_problem(PROBLEMS / "exercise_08.yaml")
    pr.spec = pr.spec.model_copy(update={"stages": pr.spec.stages.model_copy(update={
        "optimal": pr.spec.stages.optimal.model_copy(update={"baselines": [], "cubic": False})})})
    runs = {}
    for w in (1, 2):
        cfg = pr.config.model_copy(update={"optimal": pr.config.optimal.model_copy(update={"workers": w})})
        runs[w] = optimal.run(pr, StageInputs(), cfg)
    a, b = runs[1], runs[2]
    assert a.status == b.status == "ok"
    # same solves in the same order: identical multi-start table and refined optimum (bitwise,
    # each start is an independent deterministic computation)
    assert [r["T_direct"] for r in a.summary["multistart"]] == [r["T_direct"] for r in b.summary["multistart"]]
    assert a.answers["T_star"] == b.answers["T_star"]
    np.testing.assert_array_equal(a.answers["switch_times_q2"], b.answers["switch_times_q2"])


def test_forked_returns_the_value_and_recomputes_a_failed_child():
    from pipeline.util.parallel import Forked

    assert Forked(lambda: {"a": np.arange(3)}).result()["a"].tolist() == [0, 1, 2]
    assert Forked(lambda: 7, enabled=False).result() == 7
    parent = os.getpid()

    def only_in_parent():
        if os.getpid() != parent:
            os._exit(3)  # the child dies without sending anything
        return "parent"

    assert Forked(only_in_parent).result() == "parent"


def test_background_baselines_equal_inline_ones():
    """The baselines stage computed in a forked process (default) and in the parent (workers 1)."""
    from pipeline.loading import load_problem
    from pipeline.runner import run_problem

    out = {}
    for w in (1, "auto"):
        pr = load_problem(PROBLEMS / "exercise_06.yaml")
        pr.config = pr.config.model_copy(update={"optimal": pr.config.optimal.model_copy(update={"workers": w})})
        run = run_problem(pr)
        assert not run.pending and run.stages["baselines"].ok
        out[w] = run.stages["baselines"].summary["baselines"]
    assert [b["T"] for b in out[1]] == [b["T"] for b in out["auto"]]
    assert [b["feasible"] for b in out[1]] == [b["feasible"] for b in out["auto"]]


def test_idle_sees_the_parents_results_while_children_finish():
    seen = []

    def slow_square(x):
        __import__("time").sleep(0.01 * x)
        return x * x

    out = fork_map(slow_square, [5, 0, 1, 2], 2, idle=lambda done: seen.append(dict(done)))
    assert out == [25, 0, 1, 4]
    assert len(seen) == 1 and all(out[i] == v for i, v in seen[0].items())
    seen.clear()
    fork_map(slow_square, [1, 2], 1, idle=lambda done: seen.append(dict(done)))
    assert seen == [{0: 1, 1: 4}]  # serial: after the last item, with every result


def test_preloaded_modules_are_imported_before_the_background_fork(monkeypatch):
    """run_problem(preload=...) imports the caller's modules before forking a background stage
    (the child then inherits them), and only when there is a fork (workers > 1)."""
    from types import SimpleNamespace

    from pipeline import runner
    from pipeline.loading import load_problem

    events: list = []
    monkeypatch.setattr(runner, "import_module", lambda name: events.append(("import", name)))

    class _Job:
        def __init__(self, fn, enabled):
            events.append(("fork", enabled))

        def result(self):
            return None

    monkeypatch.setattr(runner, "Forked", _Job)
    monkeypatch.setattr(runner, "_run_stage", lambda name, *a, **k: events.append(("stage", name)) or
                        SimpleNamespace(ok=True, status="ok", message=""))
    for w, expected in ((2, [("stage", "optimal"), ("import", "json.tool"), ("fork", True)]),
                        (1, [("stage", "optimal"), ("fork", False)])):
        events.clear()
        pr = load_problem(PROBLEMS / "exercise_06.yaml")
        pr.config = pr.config.model_copy(update={"optimal": pr.config.optimal.model_copy(update={"workers": w})})
        monkeypatch.setattr(runner, "available_workers", lambda _w, w=w: w)
        runner.run_problem(pr, defer=True, stages=["optimal", "baselines"], preload=("json.tool",))
        assert events[:3] == expected, (w, events)


_ARMED: list = []  # the fork hook below fires once per item put here (hooks cannot be unregistered)


def _signal_in_fork_hook():
    import signal

    if _ARMED:
        _ARMED.pop()
        # directed at the main thread, which holds SIGINT blocked across the fork: os.kill(getpid) lets
        # the kernel hand it to any other thread an earlier test left running (the whole suite: the
        # test then failed, alone it passed), whose C handler does not wait for the unblock
        import threading

        signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)


os.register_at_fork(after_in_parent=_signal_in_fork_hook)


def test_a_signal_during_the_fork_is_raised_after_it_with_no_child_left(capfd, monkeypatch):
    # measured: SIGTERM inside logging's fork hook was printed as "Exception ignored ... Traceback"
    # and lost. Here SIGINT arrives inside a fork hook of the parent: held across the fork, it must
    # come out of Forked() as KeyboardInterrupt, with the child it had started stopped and reaped
    from pipeline.util import interrupt
    from pipeline.util.parallel import Forked

    real, pids = os.fork, []

    def fork():
        pid = real()
        if pid:
            pids.append(pid)
        return pid

    monkeypatch.setattr(os, "fork", fork)
    previous = interrupt.install()
    try:
        _ARMED.append(1)
        with pytest.raises(KeyboardInterrupt):
            Forked(lambda: 1)
    finally:
        _ARMED.clear()
        interrupt.restore(previous)
    assert len(pids) == 1
    with pytest.raises(ChildProcessError):  # reaped already
        os.waitpid(pids[0], os.WNOHANG)
    assert "Exception ignored" not in capfd.readouterr().err
    # and with no signal, the same fork gives the value
    assert Forked(lambda: 2).result() == 2
