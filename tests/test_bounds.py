"""Resource bounds: a simulation has a wall-time limit, and a long optimal stage shows its steps."""

from __future__ import annotations

import pytest

import pipeline
from pipeline.cli import main


@pytest.mark.parametrize("backend", ["scipy", "casadi"])
def test_a_simulation_stops_at_its_wall_time_limit(backend):
    from pipeline.control.settings import Gains, Law
    from pipeline.sim.runs import run_law

    result = pipeline.run("exercise_06", stages=["optimal"])
    problem = result.problem
    sim = problem.config.simulate.model_copy(update={"backend": backend, "max_wall_time": 1e-9})
    with pytest.raises(pipeline.PipelineError, match="simulate.max_wall_time"):
        law = Law("ctc", Gains(400.0, 40.0), limits=problem.limits)
        run_law(problem.plant, problem.robot, result.plan, law, x0=problem.x0, sim=sim, label="ctc")


def test_configured_work_is_bounded():
    doc = {"title": "t", "source": "s", "stages": {"analysis": [{"kind": "method_survey"}]},
           "config": {"optimal": {"grid": 10 ** 6}, "simulate": {"samples": 10 ** 9, "max_wall_time": 1e9}}}
    with pytest.raises(pipeline.InputError) as exc:
        pipeline.load(doc)
    text = str(exc.value)
    assert "config.optimal.grid: must be <= 2000" in text
    assert "config.simulate.samples: must be <= 100000" in text
    assert "config.simulate.max_wall_time: must be <= 3600" in text


def test_the_optimal_stage_reports_its_steps(tmp_path, capsys):
    assert main(["run", "exercise_07", "--out", str(tmp_path), "--no-index"]) == 0
    out = capsys.readouterr().out
    # one joint: two initial torque patterns (bang-bang, holding) and the straight-line start with
    # the exact Hessian (optimal.solve, up to 3 joints) on the default 24-interval grid, one
    # refinement of the structure +- they all find, then the check
    assert "optimal   3 starts on a 24-interval grid" in out
    assert out.count("optimal   start ") == 3
    assert "optimal   refinement of start 1 (structure +-)" in out
    assert "optimal   maximum-principle check" in out


def test_text_values_have_a_size_bound(tmp_path, capsys):
    f = tmp_path / "long.yaml"
    f.write_text('title: "' + "x" * 5000 + '"\nsource: s\nstages: {analysis: [{kind: method_survey}]}\n')
    assert main(["run", str(f), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    # one short line naming the key and the bound (spec.base.MAX_TEXT = 4000), not the 5000 characters
    assert f"{f}: title: string should have at most 4000 characters" in err and len(err) < 400
    assert not (tmp_path / "out").exists()


def test_a_foreign_or_corrupt_summary_in_out_is_never_replaced(tmp_path, capsys):
    for text, says in (("{not json", "corrupt"), ('{"problem": "exercise_09", "input_hash": "x"}', "not this problem")):
        out = tmp_path / says.replace(" ", "_")
        (out / "exercise_02").mkdir(parents=True)
        (out / "exercise_02" / "summary.json").write_text(text)
        assert main(["run", "exercise_02", "--out", str(out)]) == 2
        assert says in capsys.readouterr().err
        assert (out / "exercise_02" / "summary.json").read_text() == text  # untouched
    ok = tmp_path / "ok"
    assert main(["run", "exercise_02", "--out", str(ok), "-q"]) == 0
    assert main(["run", "exercise_02", "--out", str(ok), "-q"]) == 0  # our own result: replaced


def test_an_unwritable_out_is_refused_at_once(tmp_path, capsys, monkeypatch):
    """A folder without write permission. Root bypasses permission bits (and this machine's Python
    lives under /root, out of another user's reach), so a root test run asks os.access what a
    non-root owner would get: the owner's mode bits."""
    import os
    import stat

    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    if os.geteuid() == 0:
        real = os.access

        def as_owner(path, mode, *a, **k):
            bits = os.stat(path).st_mode
            need = [(os.W_OK, stat.S_IWUSR), (os.X_OK, stat.S_IXUSR), (os.R_OK, stat.S_IRUSR)]
            return real(path, mode, *a, **k) and all(bits & b for m, b in need if mode & m)

        monkeypatch.setattr(os, "access", as_owner)
    try:
        assert main(["run", "exercise_02", "--out", str(locked / "out")]) == 2
        assert "--out is not writable (no write permission on" in capsys.readouterr().err
        assert not (locked / "out").exists()
    finally:
        locked.chmod(0o755)


def test_a_diverging_analysis_fails_its_stage_with_one_line(tmp_path, capsys):
    # negative damping (c = -141): x grows like exp(141 t / 2 ...), beyond what DOP853 can follow
    # by t = 5 s; found by the fuzz test. A failed stage (exit 3), one line, no warnings flood.
    f = tmp_path / "neg.yaml"
    f.write_text("title: t\nsource: s\nstages:\n  analysis:\n"
                 "    - {kind: second_order, label: a, m: 1, c: -141, k: 5, x0: 1, v0: 0, t_eval: 1}\n")
    assert main(["run", str(f), "--out", str(tmp_path / "out"), "-q"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "stages.analysis[0] (second_order): solve_ivp failed" in err[0]
    assert "internal error" not in err[0]
