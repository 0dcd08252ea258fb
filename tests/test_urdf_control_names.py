"""Control characters in a URDF's robot, link and joint names (issue 32 item 7: raw control bytes of
a problem's input never reach report.html): an XML character reference (``&#13;``, ``&#x85;``)
puts them into a name, which the reports and the terminal would show raw. They are refused like a
problem file's own text (pipeline.spec.text), one line per name naming the file, exit 2.

Reference: XML 1.0 allows the character references &#13; (CR, C0) and &#x85; (NEL, C1) in
attribute values; pipeline.spec.text refuses both in a problem file.
"""

from __future__ import annotations

import re

import pytest

from pipeline.cli import main
from tests.test_hostile_input import URDF_TWO_LINKS

PROBLEM = ("title: t\nsource: s\nrobot: {model: urdf, urdf: two.urdf}\n"
           "task: {start: {q: [0, 0]}, goal: {q: [0.5, 0.5]}}\n"
           "stages: {optimal: {cubic: false, baselines: []}}\n")


def _run(tmp_path, capsys, robot: str = "two", **names):
    urdf = tmp_path / "two.urdf"
    urdf.write_text(URDF_TWO_LINKS.format(**{"l1": "arm", "l2": "forearm", "j1": "j1", "j2": "j2", **names})
                    .replace('<robot name="two">', f'<robot name="{robot}">'))
    f = tmp_path / "p.yaml"
    f.write_text(PROBLEM)
    code = main(["run", str(f), "--out", str(tmp_path / "out")])
    return code, capsys.readouterr().err, f, urdf


@pytest.mark.parametrize("where, names, shown, code_point", [
    ("joint", {"j1": "shoulder&#13;elbow"}, r"'shoulder\\relbow'", "000D"),
    ("link", {"l2": "fore&#x85;arm"}, r"'fore\\x85arm'", "0085"),
    ("robot", {"robot": "two&#x9b;2J"}, r"'two\\x9b2J'", "009B"),
])
def test_a_control_character_in_a_urdf_name_is_refused_naming_the_file(tmp_path, capsys, where, names, shown,
                                                                        code_point):
    code, err, f, urdf = _run(tmp_path, capsys, **names)
    assert code == 2 and "Traceback" not in err and not (tmp_path / "out").exists()
    assert not re.search(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]", err)  # the message shows it escaped, never raw
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert re.fullmatch(rf"{re.escape(str(f))}: robot\.urdf: urdf: {re.escape(str(urdf))}: <{where}> name {shown} "
                        rf"contains the control character U\+{code_point}; names may hold no control characters",
                        lines[0]), lines[0]


def test_a_name_expat_refuses_but_urdfdom_reads_is_checked_too(tmp_path, capsys):
    # XML 1.0 forbids &#x1b; (expat: not well-formed), urdfdom reads it: the built model's names
    code, err, f, urdf = _run(tmp_path, capsys, robot="two&#x1b;[2J")
    assert code == 2 and not re.search(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]", err), err
    assert f"{f}: robot.urdf: urdf: {urdf}: name 'two\\x1b[2J' contains the control character U+001B" in err


def test_two_faulty_names_are_both_reported(tmp_path, capsys):
    code, err, _, _ = _run(tmp_path, capsys, j1="a&#13;", j2="b&#x9f;")
    assert code == 2
    assert "<joint> name 'a\\r'" in err and "<joint> name 'b\\x9f'" in err


def test_ordinary_names_still_load(tmp_path, capsys):
    # the same file with plain names runs (exit 0): the check refuses only control characters
    code, err, _, _ = _run(tmp_path, capsys, j1="shoulder pan", l2="fore-arm_2")
    assert code == 0, err
