"""Bad input: one line per fault naming the file and the key, exit 2, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.loading import load_problem
from pipeline.spec.faults import InfeasibleError, InputError

ROOT = Path(__file__).resolve().parent.parent
GOOD = (ROOT / "problems" / "exercise_06.yaml").read_text()

CASES = {
    "empty": ("", r"file is empty"),
    "not_yaml": ("title: [unclosed\n  foo: : bar\n", r"not valid YAML: line 2"),
    "yaml_list": ("- a\n- b\n", r"top level must be a mapping.*list"),
    "python_tag": ('title: !!python/object/apply:os.system ["echo pwned > PWNED"]\nsource: x\nstages: {}\n',
                   r"YAML tag refused at line 1"),
    "unknown_key": (GOOD.replace("perturbation:", "perturbaton:"), r"perturbaton: unknown key, did you mean 'perturbation'\?"),
    "misspelt_nested": (GOOD.replace("torque_limits:", "torque_limit:"), r"robot\.torque_limit: unknown key, did you mean 'torque_limits'\?"),
    "wrong_type": (GOOD.replace("torque_limits: [120]", "torque_limits: [abc]"), r"robot\.torque_limits\[0\]: cannot read 'abc'"),
    "not_a_list": (GOOD.replace("torque_limits: [120]", "torque_limits: 120"), r"robot\.torque_limits: input should be a valid list \(got 120\)"),
    "zero_limit": (GOOD.replace("torque_limits: [120]", "torque_limits: [0]"), r"robot\.torque_limits\[0\]: must be > 0 \(got 0\)"),
    "negative_limit": (GOOD.replace("torque_limits: [120]", "torque_limits: [-100]"), r"robot\.torque_limits\[0\]: must be > 0 \(got -100\)"),
    "start_is_goal": (GOOD.replace('q: ["-45 deg"]', 'q: ["45 deg"]'), r"task\.goal: equals the start"),
    "unknown_model": (GOOD.replace("model: inverted_pendulum", "model: inverted_pendulm"),
                      r"robot\.model: unknown model 'inverted_pendulm', did you mean 'inverted_pendulum'\?"),
    "unknown_param": (GOOD.replace("params: {m: 1.01}", "params: {mass: 1.01}"), r"perturbation\.params\.mass: not a parameter"),
    "wrong_length": (GOOD.replace("torque_limits: [120]", "torque_limits: [120, 120]"), r"robot\.torque_limits: needs 1 value"),
    "bad_config": (GOOD + "config: {optimal: {grdi: 10}}\n", r"config\.optimal\.grdi: unknown key, did you mean 'grid'\?"),
    "bad_controller": (GOOD.replace("- {name: pid, law: pid, kP: 400, kD: 40, kI: 1000}", "- {name: pid, law: pidd, kP: 1, kD: 1}"),
                       r"stages\.track\.controllers\[3\]\.law: input should be 'ctc'"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_file_is_one_line_per_fault_exit_2_nothing_written(tmp_path, capsys, name):
    text, pattern = CASES[name]
    f = tmp_path / f"{name}.yaml"
    f.write_text(text)
    out = tmp_path / "out"
    code = main(["run", str(f), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert not out.exists(), "nothing may be written for invalid input"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and all(ln.startswith(f"{f}: ") for ln in lines), err
    assert "Traceback" not in err
    import re

    assert re.search(pattern, err), err
    assert not (tmp_path / "PWNED").exists() and not Path("PWNED").exists()


def test_holding_torque_above_limit_is_infeasible_before_any_solve(tmp_path):
    f = tmp_path / "weak.yaml"
    f.write_text(GOOD.replace("torque_limits: [120]", "torque_limits: [5]"))
    # holding torque m g l sin(45 deg) = 9.81 / sqrt(2) = 6.9367 N m > 5 (hand derivation)
    with pytest.raises(InfeasibleError, match=r"robot\.torque_limits\[0\]: infeasible: holding torque at the "
                                              r"start is \|G1\| = 6\.93672 > limit \(got 5\)"):
        load_problem(f)


def test_every_fault_is_reported_at_once(tmp_path):
    f = tmp_path / "many.yaml"
    f.write_text(GOOD.replace("torque_limits: [120]", "torque_limits: [-1]").replace("perturbation:", "perturbaton:")
                 .replace("title:", "titel:"))
    with pytest.raises(InputError) as exc:
        load_problem(f)
    keys = [k for k, _ in exc.value.faults]
    assert {"robot.torque_limits[0]", "perturbaton", "titel", "title"} <= set(keys)


def test_missing_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o")]) == 2
    assert "file not found" in capsys.readouterr().err


def test_verbose_shows_traceback(tmp_path, capsys):
    f = tmp_path / "e.yaml"
    f.write_text("")
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--verbose"]) == 2
    assert "Traceback" in capsys.readouterr().err


def test_one_bad_file_stops_all_before_running(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("")
    out = tmp_path / "out"
    assert main(["run", str(ROOT / "problems" / "exercise_06.yaml"), str(bad), "--out", str(out)]) == 2
    assert not out.exists()


def test_analysis_items_get_key_paths_and_hints(tmp_path, capsys):
    text = (ROOT / "problems" / "exercise_01.yaml").read_text()
    text = text.replace("kind: second_order, label: a", "kind: second_ordr, label: a")
    text = text.replace("label: b, m: 1, c: 2", "label: b, m: 1, cc: 2")
    f = tmp_path / "a.yaml"
    f.write_text(text)
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{f}: stages.analysis[0].kind: unknown kind 'second_ordr', did you mean 'second_order'?" in err
    assert f"{f}: stages.analysis[1].cc: unknown key, did you mean 'c'?" in err
    assert f"{f}: stages.analysis[1].c: required key is missing" in err


@pytest.mark.parametrize("edit, pattern", [
    (("params: {m: 1.01}", "params: {m: -1.01}"), r"perturbation\.params\.m: must be > 0 \(got -1\.01\)"),
    (("params: {m: 1.0, l: 1.0, c: 0.0, g: 9.81}", "params: {m: 1.0, l: 0, c: 0.0, g: 9.81}"),
     r"robot\.params\.l: must be > 0 \(got 0\)"),
    (("params: {m: 1.0, l: 1.0, c: 0.0, g: 9.81}", "params: {m: .nan, l: 1.0}"), r"robot\.params\.m: must be finite"),
    (("  torque_limits: [120]\n", ""), r"robot\.torque_limits: required by the optimal stage"),
    (("law: ctc, omega: 20, xi: 1}", "law: ctc, kP: -100, kD: 1}"),
     r"stages\.track\.controllers\[0\]\.kP: must be >= 0"),
    (("  optimal: {cubic: true", "  optimal: {cubic: yes_please"), r"stages\.optimal\.cubic: input should be a valid boolean"),
    (("model: inverted_pendulum", "model: urdf\n  urdf: nope.urdf"), r"robot\.urdf: .*file not found"),
])
def test_physical_and_structural_faults(tmp_path, capsys, edit, pattern):
    import re

    f = tmp_path / "p.yaml"
    f.write_text(GOOD.replace(*edit))
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert re.search(pattern, err), err
    assert "Traceback" not in err and not (tmp_path / "o").exists()


def test_config_types_are_strict(tmp_path, capsys):
    f = tmp_path / "p.yaml"
    f.write_text(GOOD + "config: {optimal: {multistart: true, grid: 2.5}}\n")
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "config.optimal.multistart: input should be a valid integer (got True)" in err
    assert "config.optimal.grid: input should be a valid integer (got 2.5)" in err


def test_goal_beyond_the_position_limits_is_infeasible_before_any_solve(tmp_path):
    # exercise 6's goal is -45 deg = -0.785398 rad; position limits [-0.5, 1] put it outside (hand)
    f = tmp_path / "beyond.yaml"
    f.write_text(GOOD.replace("torque_limits: [120]", "torque_limits: [120]\n  position_limits: [[-0.5, 1.0]]"))
    with pytest.raises(InfeasibleError, match=r"task\.goal\.q\[0\]: infeasible: beyond the position limits "
                                              r"\[-0\.5, 1\] \(problem file\) \(got -0\.785398\)"):
        load_problem(f)
    # planning with the torque limits only, the same file loads (the limits are then only reported)
    f.write_text(f.read_text().replace("optimal: {cubic: true,", "optimal: {state_limits: false, cubic: true,"))
    assert load_problem(f).position_limits is not None
