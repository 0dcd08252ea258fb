"""Bad input: one line per fault naming the file and the key, exit 2, nothing written.

Physical parameters (loading.physical_faults) follow rules written by hand for the 2R arm of
Fig. 15.5 (tests/reference/planar_2r.py): masses m_i and lengths l_i must be > 0, central
inertias I_i and centre distances r_i must be >= 0 (a zero is physical: a point mass, a mass at
the joint). A fault is reported as ``FILE: dotted.key: message`` (README "Exit status").
"""

from __future__ import annotations

import re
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
    # the goal equal to the start at rest is a task (T* = 0: tests/test_start_is_goal.py); in motion it is not
    "start_is_goal_in_motion": (GOOD.replace('goal: {q: ["-45 deg"], qd: [0]}', 'goal: {q: ["45 deg"], qd: [1]}')
                                .replace('start: {q: ["45 deg"], qd: [0]}', 'start: {q: ["45 deg"], qd: [1]}'),
                                r"task\.goal: equals the start in motion"),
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


GOOD_2R = """\
title: "2R validation probe"
source: "validation test"
robot:
  model: planar_2r
  params: {m1: 1.0, m2: 1.0, l1: 1.0, l2: 1.0}
  torque_limits: [100, 100]
task:
  start: {q: [0, 0], qd: [0, 0]}
  goal: {q: ["90 deg", 0], qd: [0, 0]}
perturbation:
  params: {m1: 1.1, m2: 1.1}
stages:
  optimal: {cubic: false}
"""

# (section, key, bad value, the rule by hand)
BAD = [
    ("robot", "l2", 0.0, "must be > 0"),
    ("robot", "l2", -1.0, "must be > 0"),
    ("robot", "l1", -0.5, "must be > 0"),
    ("robot", "m1", 0.0, "must be > 0"),
    ("robot", "m2", -2.0, "must be > 0"),
    ("robot", "I1", -0.1, "must be >= 0"),
    ("robot", "I2", -1e-9, "must be >= 0"),
    ("robot", "r2", -0.5, "must be >= 0"),
    ("robot", "r1", -1.0, "must be >= 0"),
    ("perturbation", "l2", 0.0, "must be > 0"),
    ("perturbation", "m1", 0.0, "must be > 0"),
    ("perturbation", "m2", -1.1, "must be > 0"),
    ("perturbation", "I1", -0.1, "must be >= 0"),
    ("perturbation", "r2", -0.5, "must be >= 0"),
]


def _with(section: str, key: str, value: float) -> str:
    if section == "robot":
        return GOOD_2R.replace("params: {m1: 1.0, m2: 1.0, l1: 1.0, l2: 1.0}",
                            f"params: {{m1: 1.0, m2: 1.0, l1: 1.0, l2: 1.0, {key}: {value}}}"
                            if key not in ("m1", "m2", "l1", "l2") else
                            "params: {" + ", ".join(f"{k}: {value if k == key else 1.0}"
                                                    for k in ("m1", "m2", "l1", "l2")) + "}")
    return GOOD_2R.replace("params: {m1: 1.1, m2: 1.1}",
                        "params: {" + ", ".join(f"{k}: {v}" for k, v in {"m1": 1.1, "m2": 1.1, key: value}.items()) + "}")


@pytest.mark.parametrize("section,key,value,rule", BAD, ids=[f"{s}.{k}={v}" for s, k, v, _ in BAD])
def test_unphysical_indexed_parameter_exit_2_names_the_key(tmp_path, capsys, section, key, value, rule):
    # reference: the hand rules of the module docstring (m_i, l_i > 0; I_i, r_i >= 0)
    f = tmp_path / "p.yaml"
    f.write_text(_with(section, key, value))
    out = tmp_path / "out"
    code = main(["run", str(f), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert not out.exists(), "nothing may be written for invalid input"
    assert re.search(rf"^{re.escape(str(f))}: {section}\.params\.{key}: {re.escape(rule)}", err, re.M), err
    # the message shows the offending value
    assert f"(got {value:g})" in err, err
    assert "Traceback" not in err


BOUNDARY = [("robot", {"I1": 0.0}), ("robot", {"I2": 0.0}), ("robot", {"r1": 0.0, "I1": 0.1}),
            ("perturbation", {"I1": 0.0}), ("perturbation", {"r1": 0.0, "I1": 0.2})]


@pytest.mark.parametrize("section,extra", BOUNDARY, ids=[f"{s}.{e}" for s, e in BOUNDARY])
def test_boundary_values_that_are_physical_load(section, extra):
    # reference: a zero central inertia (point mass) or a mass at the joint (r1 = 0, with I1 > 0
    # so that D(q) stays positive definite: det D = (m1 r1^2 + I1) (m2 r2^2 + I2) + ... > 0 by
    # hand) is physical; loading (validation only, no solve) must accept them
    import yaml

    from pipeline.loading import load_problem

    data = yaml.safe_load(GOOD_2R)
    data["robot" if section == "robot" else "perturbation"]["params"].update(extra)
    p = load_problem(data)
    params = (p.robot if section == "robot" else p.plant).params
    for k, v in extra.items():
        assert params[k] == pytest.approx(v, abs=0)


def test_two_faults_are_both_reported(tmp_path, capsys):
    # reference: README "every fault reported at once": l2 <= 0 in the robot and m1 <= 0 in the plant
    f = tmp_path / "p.yaml"
    f.write_text(GOOD_2R.replace("l2: 1.0}", "l2: -1.0}").replace("{m1: 1.1, m2: 1.1}", "{m1: 0, m2: 1.1}"))
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert re.search(r": robot\.params\.l2: must be > 0 \(got -1\)", err), err
    assert re.search(r": perturbation\.params\.m1: must be > 0 \(got 0\)", err), err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("value,rule", [(".nan", "must be finite"), ("'1 furlong'", "cannot read '1 furlong'"),
                                        ("'--pi'", "cannot read '--pi'")])
def test_unreadable_indexed_parameter_is_keyed_by_name(tmp_path, capsys, value, rule):
    # reference: README fault format FILE: dotted.key: message; the key is the parameter (l2),
    # not the whole map (robot.params); NaN and unknown units are not quantities (spec/units.py)
    f = tmp_path / "p.yaml"
    f.write_text(GOOD_2R.replace("l2: 1.0}", f"l2: {value}}}"))
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert re.search(rf"^{re.escape(str(f))}: robot\.params\.l2: {re.escape(rule)}", err, re.M), err
    assert not (tmp_path / "o").exists()


# ---- files as people write them ------------------------------------------------------------------
def _exit_2(tmp_path, capsys, text: str, name: str = "p") -> tuple[Path, str]:
    """Run a problem text; assert the input-error contract (exit 2, every line 'FILE: ...', nothing
    written); return (file, stderr)."""
    f = tmp_path / f"{name}.yaml"
    f.write_text(text)
    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert not out.exists() and "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and all(ln.startswith(f"{f}: ") for ln in lines), err
    return f, err


def test_a_yaml_merge_key_is_plain_data(tmp_path):
    # reference: the YAML merge-key type (yaml.org/type/merge): the merged mapping's keys, then the
    # mapping's own keys override them; so the file reads as the one written out by hand
    merged = GOOD_2R.replace("params: {m1: 1.0, m2: 1.0, l1: 1.0, l2: 1.0}",
                             "params: &nominal {m1: 1.0, m2: 1.0, l1: 1.0, l2: 1.0}") \
        .replace("params: {m1: 1.1, m2: 1.1}", "params: {<<: *nominal, m1: 1.1, m2: 1.1}")
    by_hand = GOOD_2R.replace("params: {m1: 1.1, m2: 1.1}", "params: {m1: 1.1, m2: 1.1, l1: 1.0, l2: 1.0}")
    f, g = tmp_path / "merged.yaml", tmp_path / "by_hand.yaml"
    f.write_text(merged)
    g.write_text(by_hand)
    a, b = load_problem(f), load_problem(g)
    assert a.spec.perturbation.params == {"m1": 1.1, "m2": 1.1, "l1": 1.0, "l2": 1.0}
    assert a.spec == b.spec and a.plant.params == b.plant.params


@pytest.mark.parametrize("text, pattern", [
    ("a: &d {x: 1}\nb: {<<: *d, y: 1, y: 2}\n", r"duplicate key 'y' \(first at line 2\) at line 2"),
    ("b: {<<: 3}\n", r"expected a mapping or list of mappings for merging, but found scalar at line 1"),
])
def test_a_merge_key_keeps_the_duplicate_check_and_refuses_a_scalar(tmp_path, capsys, text, pattern):
    import re

    _, err = _exit_2(tmp_path, capsys, text)
    assert re.search(pattern, err), err


GRAVITY_PARAMS = {  # a problem per model that has a gravity parameter g, with g < 0
    "pendulum": "model: pendulum\n  params: {m: 1.0, l: 1.0, g: -9.81}",
    "inverted_pendulum": "model: inverted_pendulum\n  params: {m: 1.0, l: 1.0, g: -9.81}",
    "planar_2r": "model: planar_2r\n  params: {m1: 1.0, m2: 1.0, l1: 1.0, l2: 1.0, g: -9.81}",
    "planar_pr": "model: planar_pr\n  params: {m1: 1.0, m2: 1.0, l2: 1.0, g: -9.81}",
    "chain": "model: chain\n  chain: [{type: revolute, mass: 1.0, com: [1, 0, 0]}]\n  params: {g: -9.81}",
}


@pytest.mark.parametrize("model", sorted(GRAVITY_PARAMS))
def test_a_negative_gravity_magnitude_is_refused_for_every_model(tmp_path, capsys, model):
    # g is a magnitude (its direction is the model's): g < 0 turns gravity upside down silently
    n = 2 if model.startswith("planar") else 1
    text = (f"title: t\nsource: s\nrobot:\n  {GRAVITY_PARAMS[model]}\n"
            f"task: {{start: {{q: {[0.0] * n}}}, goal: {{q: {[0.5] * n}}}}}\n"
            "stages: {analysis: [{kind: method_survey}]}\n")
    f, err = _exit_2(tmp_path, capsys, text)
    assert f"{f}: robot.params.g: must be >= 0 (got -9.81)" in err, err


def test_a_negative_gravity_magnitude_of_the_plant_is_refused(tmp_path, capsys):
    f, err = _exit_2(tmp_path, capsys, GOOD.replace("params: {m: 1.01}", "params: {g: -9.81}"))
    assert f"{f}: perturbation.params.g: must be >= 0 (got -9.81)" in err, err


REFERENCE = """\
title: cubic reference
source: test
robot: {model: pendulum, params: {m: 1.0, l: 1.0}}
task: {start: {q: [0]}, goal: {q: [0.5]}}
stages: {reference: {kind: cubic, duration: DURATION}}
"""


def test_a_reference_duration_has_a_lower_bound_as_it_has_an_upper_one(tmp_path, capsys):
    # bounds by hand: at least 1 ms (schema.MIN_DURATION), at most 1e3 s (spec.units time bound)
    f, err = _exit_2(tmp_path, capsys, REFERENCE.replace("DURATION", "1e-4"))
    assert f"{f}: stages.reference.duration: must be >= 0.001 (got 0.0001)" in err, err
    _, err = _exit_2(tmp_path, capsys, REFERENCE.replace("DURATION", "1001"))
    assert "stages.reference.duration: " in err and "1001" in err, err
    for text, seconds in (("'1 ms'", 1e-3), ("1e3", 1e3)):  # both bounds are inclusive
        ok = tmp_path / "ok.yaml"
        ok.write_text(REFERENCE.replace("DURATION", text))
        assert load_problem(ok).spec.stages.reference.duration == pytest.approx(seconds, rel=1e-15)


def test_a_folder_or_a_pipe_given_as_the_problem_says_what_it_is(tmp_path, capsys):
    import os

    folder = tmp_path / "problem.yaml"
    folder.mkdir()
    assert main(["run", str(folder), "--out", str(tmp_path / "o")]) == 2
    assert f"{folder}: exists but is a folder, not a YAML file" in capsys.readouterr().err
    pipe = tmp_path / "pipe.yaml"
    os.mkfifo(pipe)  # reading it would wait for a writer forever
    assert main(["run", str(pipe), "--out", str(tmp_path / "o")]) == 2
    assert f"{pipe}: exists but is not a regular file (a device, a pipe or a socket)" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_folder_given_as_the_urdf_says_so(tmp_path, capsys):
    (tmp_path / "arm.urdf").mkdir()
    f, err = _exit_2(tmp_path, capsys, GOOD.replace("model: inverted_pendulum", "model: urdf\n  urdf: arm.urdf"))
    assert f"{f}: robot.urdf: urdf: {tmp_path / 'arm.urdf'} exists but is a folder, not a URDF file" in err, err


def test_control_characters_in_text_are_refused_with_their_keys(tmp_path, capsys):
    # YAML escapes put raw control bytes into strings: a terminal escape (ESC, U+001B) in the
    # title, a bell (U+0007) in a note; tab and newline are text and stay allowed
    text = GOOD.replace(GOOD.splitlines()[0], 'title: "clear\\e[2J screen"', 1)
    text = text.replace("notes:\n", 'notes:\n  - "tab\\tand\\nnewline are fine"\n  - "a bell\\a here"\n', 1)
    f, err = _exit_2(tmp_path, capsys, text)
    assert f"{f}: title: contains the control character U+001B at character 6" in err, err
    assert f"{f}: notes[1]: contains the control character U+0007 at character 7" in err, err
    assert "notes[0]" not in err and "\x1b" not in err and "\x07" not in err


def test_control_characters_are_refused_in_a_document_given_as_a_dict():
    # the API path (pipeline.load(dict)) meets the same rule; the schema's faults come with it
    doc = {"title": "bad\x00title", "source": "s", "stages": {"analysis": [{"kind": "method_survey"}]},
           "robot": {"model": "pendulum", "params": {"m": 1.0, "l": 1.0}, "ee_frame\x7f": "x"}}
    with pytest.raises(InputError) as exc:
        load_problem(doc)
    keys = dict(exc.value.faults)
    assert keys["title"].startswith("contains the control character U+0000 at character 4")
    assert keys["robot"].startswith("a key contains the control character U+007F")
