"""Issue 14, class 5: validation of indexed parameters (pipeline.loading._physical_faults).

Reference: the physical rules written by hand for the 2R arm of Fig. 15.5 (tests/reference/
planar_2r.py): masses m_i and lengths l_i must be > 0, central inertias I_i and centre distances
r_i must be >= 0 (a zero is physical: a point mass, a mass at the joint). A fault is reported as
``FILE: dotted.key: message`` with exit status 2 and nothing written (README "Exit status").
"""

from __future__ import annotations

import re

import pytest

from pipeline.cli import main

GOOD = """\
title: "2R validation probe"
source: "issue 14 test"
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
        return GOOD.replace("params: {m1: 1.0, m2: 1.0, l1: 1.0, l2: 1.0}",
                            f"params: {{m1: 1.0, m2: 1.0, l1: 1.0, l2: 1.0, {key}: {value}}}"
                            if key not in ("m1", "m2", "l1", "l2") else
                            "params: {" + ", ".join(f"{k}: {value if k == key else 1.0}"
                                                    for k in ("m1", "m2", "l1", "l2")) + "}")
    return GOOD.replace("params: {m1: 1.1, m2: 1.1}",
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

    data = yaml.safe_load(GOOD)
    data["robot" if section == "robot" else "perturbation"]["params"].update(extra)
    p = load_problem(data)
    params = (p.robot if section == "robot" else p.plant).params
    for k, v in extra.items():
        assert params[k] == pytest.approx(v, abs=0)


def test_two_faults_are_both_reported(tmp_path, capsys):
    # reference: README "every fault reported at once": l2 <= 0 in the robot and m1 <= 0 in the plant
    f = tmp_path / "p.yaml"
    f.write_text(GOOD.replace("l2: 1.0}", "l2: -1.0}").replace("{m1: 1.1, m2: 1.1}", "{m1: 0, m2: 1.1}"))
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
    f.write_text(GOOD.replace("l2: 1.0}", f"l2: {value}}}"))
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert re.search(rf"^{re.escape(str(f))}: robot\.params\.l2: {re.escape(rule)}", err, re.M), err
    assert not (tmp_path / "o").exists()
