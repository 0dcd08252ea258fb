"""The CLI end to end into tmp_path: files written, contract of summary.json, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.cli import main

ROOT = Path(__file__).resolve().parent.parent
EX06 = ROOT / "problems" / "exercise_06.yaml"
KEYS_06 = ["T_star", "switch_times", "open_loop_final_error_q", "open_loop_final_error_qd", "ctc_final_error_q",
           "ctc_final_error_qd", "ctc_peak_torque", "ctc_saturated_final_error_q", "ctc_saturated_final_error_qd",
           "cubic_min_time"]


@pytest.fixture(scope="module")
def ex06_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    proc = subprocess.run([sys.executable, "-m", "pipeline", "run", str(EX06), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return out, proc


def test_run_writes_the_contract(ex06_out):
    out, proc = ex06_out
    folder = out / "exercise_06"
    for name in ("summary.json", "report.md", "report.html", "paths.svg", "torques.svg", "errors.svg"):
        assert (folder / name).is_file(), name
    s = json.loads((folder / "summary.json").read_text())
    assert s["problem"] == "exercise_06" and s["title"] and s["assumptions"]
    assert set(KEYS_06) <= set(s["answers"])
    assert {"optimal", "replay", "track"} <= set(s["stages"])
    assert all(st["status"] == "ok" for st in s["stages"].values())
    assert "wall_time_s" not in json.dumps(s), "wall times go to timing.json, not summary.json"
    assert len(s["input_hash"]) == 64 and s["versions"]["casadi"]
    assert s["resolved"]["config"]["simulate"]["rtol"] <= 1e-10
    assert isinstance(s["answers"]["T_star"], float) and isinstance(s["answers"]["switch_times"], list)
    assert not [p for p in out.iterdir() if p.name.startswith(".")], "no temporary folders left"


def test_progress_line_per_stage(ex06_out):
    _, proc = ex06_out
    for stage in ("optimal", "replay", "track"):
        assert f"{stage}" in proc.stdout
    assert "report" in proc.stdout


def test_report_html_is_self_contained(ex06_out):
    out, _ = ex06_out
    html = (out / "exercise_06" / "report.html").read_text()
    assert html.count("<svg") >= 3
    assert 'src="' not in html  # no external images or scripts
    assert "(15.100)" in html  # the misprint met by this problem


def test_index_written(ex06_out):
    out, _ = ex06_out
    assert "exercise_06/report.html" in (out / "index.html").read_text()


def test_list(capsys):
    assert main(["list"]) == 0
    assert "exercise_06" in capsys.readouterr().out


@pytest.mark.parametrize("args", [["--help"], ["run", "--help"], ["list", "--help"]])
def test_help(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 0
    assert "usage" in capsys.readouterr().out


def test_failed_stage_exits_3_and_still_writes_report(tmp_path, capsys):
    f = tmp_path / "tight.yaml"
    # max_iter 1 cannot converge: the optimal stage fails, replay/track are not run
    f.write_text(EX06.read_text() + "config: {optimal: {max_iter: 1}}\n")
    code = main(["run", str(f), "--out", str(tmp_path / "out")])
    assert code == 3
    s = json.loads((tmp_path / "out" / "tight" / "summary.json").read_text())
    assert s["status"] == "failed" and s["stages"]["optimal"]["status"] == "failed"
    assert s["stages"]["replay"]["status"] == "failed" and "needs stage" in s["stages"]["replay"]["message"]
    assert "stages.optimal: failed" in capsys.readouterr().err


def test_rerun_replaces_atomically(tmp_path):
    out = tmp_path / "out"
    assert main(["run", str(EX06), "--out", str(out), "-q"]) == 0
    (out / "exercise_06" / "stale.txt").write_text("old")
    assert main(["run", str(EX06), "--out", str(out), "-q"]) == 0
    assert not (out / "exercise_06" / "stale.txt").exists()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_two_problems_with_one_stem_are_refused_before_anything_runs(tmp_path, capsys):
    from pipeline.spec.resources import shipped_problem

    text = shipped_problem("exercise_02").read_text()
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "p.yaml").write_text(text)
    out = tmp_path / "out"
    code = main(["run", str(tmp_path / "a" / "p.yaml"), str(tmp_path / "b" / "p.yaml"), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "writes results to 'p/'" in err and not out.exists()


def test_out_that_is_a_file_is_refused_at_once(tmp_path, capsys):
    f = tmp_path / "out"
    f.write_text("not a folder")
    assert main(["run", "exercise_02", "--out", str(f)]) == 2
    assert "--out is an existing file" in capsys.readouterr().err
    assert f.read_text() == "not a folder"


def test_run_by_name_and_version(tmp_path, capsys):
    from pipeline import __version__

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"pipeline {__version__}"
    assert main(["run", "exercise_03", "--out", str(tmp_path), "-q"]) == 0
    assert (tmp_path / "exercise_03" / "summary.json").is_file()
    assert main(["run", "exercize_03", "--out", str(tmp_path / "x")]) == 2
    assert "did you mean 'exercise_03'" in capsys.readouterr().err


def test_a_closed_pipe_is_not_an_error():
    import os
    import subprocess
    import sys

    # `pipeline list | head -0`: the reader is gone before the first line; the CLI must end quietly
    r, w = os.pipe()
    os.close(r)
    try:
        p = subprocess.run([sys.executable, "-m", "pipeline", "list"], stdout=w, stderr=subprocess.PIPE, timeout=60)
    finally:
        os.close(w)
    err = p.stderr.decode()
    assert p.returncode == 0 and err == "", err
