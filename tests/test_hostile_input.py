"""Hostile problem files: markup in text fields, non-finite or huge numbers, units of the wrong
kind, duplicate names (controllers, chain joints, URDF joints and links), signals, fuzzed
documents, determinism."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest
import yaml

from pipeline.cli import main

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"


def _run(tmp_path, text: str, capsys, name: str = "p") -> tuple[int, str, Path, Path]:
    f = tmp_path / f"{name}.yaml"
    f.write_text(text)
    out = tmp_path / "out"
    code = main(["run", str(f), "--out", str(out)])
    return code, capsys.readouterr().err, f, out


# ---- 1. markup from every text field is escaped in report.html and index.html -----------------------
MARKUP = {
    "title": "<script>alert('title')</script>",
    "source": "<img src=x onerror=alert('source')>",
    "notes": "<script>alert('notes')</script>",
    "assumptions": "<b onmouseover=alert('assumptions')>x</b>",
    "chain_name": "<svg onload=alert('chain')>",
    "joint_name": "<iframe src=javascript:alert('joint')>",
    "description": "<script>alert('perturbation')</script>",
}
HOSTILE = f"""
title: {json.dumps(MARKUP['title'] + ' | pipe')}
source: {json.dumps(MARKUP['source'])}
notes: [{json.dumps(MARKUP['notes'] + chr(10) + '# not a heading')}]
assumptions: [{json.dumps(MARKUP['assumptions'])}]
robot:
  model: chain
  chain:
    name: {json.dumps(MARKUP['chain_name'])}
    links:
      - {{type: revolute, axis: z, mass: 1.0, com: [1, 0, 0], inertia: 0, name: {json.dumps(MARKUP['joint_name'])}}}
perturbation:
  params: {{mass_scale: 1.1}}
  description: {json.dumps(MARKUP['description'])}
stages:
  analysis:
    - {{kind: linearize, system: robot, x0: [0, 0], u0: [0]}}
"""


def test_markup_in_every_text_field_is_escaped_in_html(tmp_path, capsys):
    code, err, f, out = _run(tmp_path, HOSTILE, capsys, "hostile")
    assert code == 0, err
    html = {"report.html": (out / "hostile" / "report.html").read_text(),
            "index.html": (out / "index.html").read_text()}
    for page, text in html.items():
        for field, raw in MARKUP.items():
            assert raw not in text, f"{field} appears unescaped in {page}"
        assert not re.search(r"<(script|img|iframe|svg onload|b onmouseover)", text), page
    rep = html["report.html"]
    for field in ("title", "source", "notes", "assumptions", "chain_name"):
        esc = MARKUP[field].replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
        assert esc.replace("'", "&#39;") in rep, f"{field} not shown escaped in report.html"
    assert "&lt;script&gt;alert(&#39;title&#39;)&lt;/script&gt;" in html["index.html"]
    # the Markdown keeps the text but no line break escapes its list item or table cell
    md = (out / "hostile" / "report.md").read_text()
    assert "\n# not a heading" not in md
    index_md = (out / "index.md").read_text()
    row = next(ln for ln in index_md.splitlines() if "hostile" in ln)
    assert "\\| pipe" in row and row.count(" | ") == 5


def test_templates_mark_no_problem_text_safe():
    for t in (ROOT / "pipeline" / "report" / "templates").glob("*.html.j2"):
        uses = re.findall(r"\{\{([^}]*)\|\s*safe", t.read_text())
        assert all(u.strip() == "svg" for u in uses), (t.name, uses)  # only the SVG figures we drew


# ---- 2. every number finite and within a physical bound, before any solve ----------------------------
EX08 = (PROBLEMS / "exercise_08.yaml").read_text()
EX02 = (PROBLEMS / "exercise_02.yaml").read_text()
EX395 = (PROBLEMS / "example_395.yaml").read_text()
CHAIN = HOSTILE.replace("mass: 1.0", "mass: MASS").replace("inertia: 0", "inertia: INERTIA")


def _expect_input_error(tmp_path, capsys, text, key, pattern, name="p"):
    code, err, f, out = _run(tmp_path, text, capsys, name)
    assert code == 2, err
    assert not out.exists(), "nothing may be written for invalid input"
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert all(ln.startswith(f"{f}: ") for ln in lines), err
    hit = [ln for ln in lines if re.match(rf"{re.escape(str(f))}: {key}: ", ln)]
    assert hit, f"no line for {key}: {err}"
    assert re.search(pattern, hit[0]), hit[0]


NONFINITE = {
    # (text, edit, key, message)
    "pi_over_zero": (EX08, ('goal: {q: ["90 deg", 0]', 'goal: {q: ["pi/0", 0]'), r"task\.goal\.q\[0\]", "division by zero"),
    "overflow_string": (EX08, ('goal: {q: ["90 deg", 0]', 'goal: {q: ["1e400 deg", 0]'), r"task\.goal\.q\[0\]", "must be finite"),
    "overflow_number": (EX08, ("torque_limits: [100, 100]", "torque_limits: [100, 1e400]"), r"robot\.torque_limits\[1\]", "finite"),
    "inf_param": (EX08, ("params: {m1: 1.0, m2: 1.0, l1: 1.0, l2: 1.0}", "params: {m1: .inf, m2: 1.0, l1: 1.0, l2: 1.0}"),
                  r"robot\.params\.m1", "must be finite"),
    "nan_perturbation": (EX08, ("params: {m1: 1.1, m2: 1.1}", "params: {m1: .nan, m2: 1.1}"), r"perturbation\.params\.m1",
                         "must be finite"),
    "huge_mass": (EX08, ("params: {m1: 1.1, m2: 1.1}", "params: {m1: 1e300, m2: 1.1}"), r"perturbation\.params\.m1",
                  r"must be <= 100000 \(SI\) for a physical arm"),
    "huge_length": (EX08, ("l1: 1.0,", "l1: 1e200,"), r"robot\.params\.l1", r"must be <= 1000"),
    "huge_torque_limit": (EX08, ("torque_limits: [100, 100]", "torque_limits: [1e308, 100]"), r"robot\.torque_limits\[0\]",
                          r"must be <= 1e\+12 N m"),
    "inf_gain": (EX08, ("omega: 20, xi: 1}", "omega: .inf, xi: 1}"), r"stages\.track\.controllers\[0\]\.omega", "finite"),
    "huge_gain": (EX08, ("omega: 20, xi: 1}", "omega: 1e300, xi: 1}"), r"stages\.track\.controllers\[0\]\.omega", "<= 1e"),
    "nan_initial_error": (EX08, ("  track:\n", "  track:\n    initial_error: [.nan, 0]\n"), r"stages\.track\.initial_error\[0\]",
                          "finite"),
    "huge_initial_error": (EX08, ("  track:\n", "  track:\n    initial_error: [1e30, 0]\n"),
                           r"stages\.track\.initial_error\[0\]", "<= 1000"),
    "inf_setpoint_time": (EX395, ("until: 3.0", "until: .inf"), r"stages\.reference\.setpoints\[0\]\.until", "finite"),
    "huge_setpoint_time": (EX395, ("until: 3.0", "until: 1e9"), r"stages\.reference\.setpoints\[0\]\.until", "<= 1000 s"),
    "nan_analysis": (EX02, ("c: 1,", "c: .nan,"), r"stages\.analysis\[0\]\.c", "finite"),
    "overflow_analysis": (EX02, ("kP: 12,", "kP: 1e400,"), r"stages\.analysis\[0\]\.kP", "finite"),
    "huge_analysis_time": (EX02, ("t_sim: 30", "t_sim: 1e12"), r"stages\.analysis\[0\]\.t_sim", "<= 1000 s"),
    "huge_analysis_number": (EX02, ("k: 4,", "k: 1e200,"), r"stages\.analysis\[0\]\.k", r"<= 1e\+?12"),
    "chain_mass_inf": (CHAIN.replace("MASS", ".inf").replace("INERTIA", "0"), None, r"robot\.chain", r"mass: must be <= "),
    "chain_mass_huge": (CHAIN.replace("MASS", "1e300").replace("INERTIA", "0"), None, r"robot\.chain", r"mass: must be <= "),
    "chain_inertia_nan": (CHAIN.replace("MASS", "1").replace("INERTIA", ".nan"), None, r"robot\.chain", r"inertia: .*finite"),
    "chain_inertia_huge": (CHAIN.replace("MASS", "1").replace("INERTIA", "[1e300, 1, 1]"), None, r"robot\.chain",
                           r"inertia: .*within"),
    "chain_origin_inf": (CHAIN.replace("MASS", "1").replace("INERTIA", "0").replace("com: [1, 0, 0]", "com: [.inf, 0, 0]"),
                         None, r"robot\.chain", r"com: must be 3 finite numbers"),
}


@pytest.mark.parametrize("name", sorted(NONFINITE))
def test_non_finite_or_huge_numbers_are_input_errors(tmp_path, capsys, name):
    text, edit, key, pattern = NONFINITE[name]
    if edit is not None:
        assert edit[0] in text, edit
        text = text.replace(*edit, 1)
    code, err, f, out = _run(tmp_path, text, capsys)
    assert code == 2, err
    assert not out.exists() and "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert all(ln.startswith(f"{f}: ") for ln in lines), err
    assert any(re.match(rf"{re.escape(str(f))}: {key}\S*: .*{pattern}", ln) for ln in lines), err


# ---- 3. units of the wrong kind ---------------------------------------------------------------------
UNITS = {
    "length_for_revolute_angle": (EX08, ('goal: {q: ["90 deg", 0]', 'goal: {q: ["45 mm", 0]'), r"task\.goal\.q\[0\]",
                                  r"unit 'mm' is a length, expected an angle"),
    "angle_for_prismatic_length": ((PROBLEMS / "exercise_09.yaml").read_text(), ('goal: {q: [1.0, "90 deg"]', 'goal: {q: ["10 deg", "90 deg"]'),
                                   r"task\.goal\.q\[0\]", r"unit 'deg' is an angle, expected a length"),
    "pi_for_prismatic_length": ((PROBLEMS / "exercise_09.yaml").read_text(), ('goal: {q: [1.0, "90 deg"]', 'goal: {q: ["pi/2", "90 deg"]'),
                                r"task\.goal\.q\[0\]", r"pi is an angle; expected a length"),
    "time_for_velocity_of_angle": (EX08, ('start: {q: [0, 0], qd: [0, 0]}', 'start: {q: [0, 0], qd: ["2 s", 0]}'),
                                   r"task\.start\.qd\[0\]", r"unit 's' is a time, expected a joint coordinate"),
    "angle_for_torque": (EX08, ("torque_limits: [100, 100]", 'torque_limits: ["100 deg", 100]'), r"robot\.torque_limits\[0\]",
                         r"unit 'deg' is an angle, expected a torque"),
    "mass_for_length": (EX08, ("l1: 1.0,", 'l1: "500 g",'), r"robot\.params\.l1", r"unit 'g' is a mass, expected a length"),
    "length_for_mass": (EX08, ("params: {m1: 1.1, m2: 1.1}", 'params: {m1: "3 cm", m2: 1.1}'), r"perturbation\.params\.m1",
                        r"unit 'cm' is a length, expected a mass"),
    "angle_for_time": (EX395, ("until: 3.0", 'until: "3 deg"'), r"stages\.reference\.setpoints\[0\]\.until",
                       r"unit 'deg' is an angle, expected a time"),
    "length_for_setpoint_angle": (EX395, ('- {q: ["pi/2"], until: 3.0}', '- {q: ["2 m"], until: 3.0}'),
                                  r"stages\.reference\.setpoints\[0\]\.q\[0\]", r"unit 'm' is a length, expected an angle"),
    "mass_for_initial_error": (EX08, ("  track:\n", '  track:\n    initial_error: ["1 kg", 0]\n'),
                               r"stages\.track\.initial_error\[0\]", r"unit 'kg' is a mass"),
    "length_for_analysis_time": (EX02, ("t_sim: 30", 't_sim: "30 m"'), r"stages\.analysis\[0\]\.t_sim",
                                 r"unit 'm' is a length, expected a time"),
    "unit_for_plain_number": (EX08, ("params: {m1: 1.1, m2: 1.1}", 'params: {m1: 1.1, m2: 1.1, g: "9.81 m"}'),
                              r"perturbation\.params\.g", r"expected a plain number"),
}


@pytest.mark.parametrize("name", sorted(UNITS))
def test_units_of_the_wrong_kind_are_input_errors(tmp_path, capsys, name):
    text, edit, key, pattern = UNITS[name]
    assert edit[0] in text, edit
    _expect_input_error(tmp_path, capsys, text.replace(*edit, 1), key, pattern)


def test_units_of_the_right_kind_are_converted():
    from pipeline.loading import load_problem

    text = (PROBLEMS / "exercise_09.yaml").read_text().replace('goal: {q: [1.0, "90 deg"]', 'goal: {q: ["1000 mm", "pi/2"]')
    text = text.replace("torque_limits: [100, 100]", 'torque_limits: ["100 N", "100 N m"]')
    p = load_problem(yaml.safe_load(text))
    assert p.qf.tolist() == pytest.approx([1.0, 1.5707963267948966])
    assert p.limits.tolist() == [100.0, 100.0]


def test_parse_quantity_kinds():
    from pipeline.spec.units import parse_quantity

    assert parse_quantity("20 ms", "time") == pytest.approx(0.02)
    assert parse_quantity("500 g", "mass") == pytest.approx(0.5)
    assert parse_quantity("-pi/4", "angle") == pytest.approx(-0.7853981633974483)
    for value, kind in (("45 mm", "angle"), ("100 deg", "torque"), ("500 g", "length"), ("pi", "time"),
                        ("pi/0", None), ("1e400", None), (float("nan"), "mass"), (10 ** 400, None), (True, None)):
        with pytest.raises(ValueError):
            parse_quantity(value, kind)


# ---- 4. duplicate controller names ---------------------------------------------------------------------
def test_duplicate_controller_names_are_input_errors(tmp_path, capsys):
    text = EX08.replace("name: ctc_saturated,", "name: ctc,")
    _expect_input_error(tmp_path, capsys, text, r"stages\.track\.controllers\[1\]\.name",
                        r"duplicate of controllers\[0\] \(got 'ctc'\)")


CHAIN_TWO_LINKS = """\
title: two links
source: test
robot:
  model: chain
  chain:
    - {type: revolute, mass: 1.0, com: [0.5, 0, 0], name: shoulder}
    - {type: revolute, origin: [1, 0, 0], mass: 1.0, com: [0.5, 0, 0], name: shoulder}
stages: {analysis: [{kind: method_survey}]}
"""


def test_duplicate_joint_names_of_a_chain_are_input_errors(tmp_path, capsys):
    # joint names address joints (locked_joints, the reports' rows): two of one name are ambiguous
    _expect_input_error(tmp_path, capsys, CHAIN_TWO_LINKS, r"robot\.chain",
                        r"^.*: chain\[1\]\.name: duplicate of chain\[0\] \(got 'shoulder'\)$")


URDF_TWO_LINKS = """<robot name="two">
  <link name="base"/>
  <link name="{l1}"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0.01"/></inertial></link>
  <link name="{l2}"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0.01"/></inertial></link>
  <joint name="{j1}" type="revolute"><parent link="base"/><child link="{l1}"/><axis xyz="0 0 1"/>
    <limit effort="10" velocity="2" lower="-3" upper="3"/></joint>
  <joint name="{j2}" type="revolute"><parent link="{l1}"/><child link="{l2}"/><origin xyz="1 0 0"/>
    <axis xyz="0 0 1"/><limit effort="10" velocity="2" lower="-3" upper="3"/></joint>
</robot>"""


@pytest.mark.parametrize("names, tag, name", [
    (dict(l1="arm", l2="forearm", j1="j", j2="j"), "joint", "j"),
    (dict(l1="arm", l2="arm", j1="j1", j2="j2"), "link", "arm")])
def test_duplicate_joint_or_link_names_of_a_urdf_are_one_line_naming_the_file(tmp_path, capsys, names, tag, name):
    # urdfdom only says "not a valid URDF model" (and prints the reason on the C++ stderr)
    urdf = tmp_path / "two.urdf"
    urdf.write_text(URDF_TWO_LINKS.format(**names))
    text = ("title: t\nsource: s\nrobot: {model: urdf, urdf: two.urdf}\n"
            "stages: {analysis: [{kind: method_survey}]}\n")
    _expect_input_error(tmp_path, capsys, text, r"robot\.urdf",
                        rf"^.*: robot\.urdf: urdf: {re.escape(str(urdf))}: {tag} name '{name}' is given to "
                        rf"more than one <{tag}>$")


# ---- 2b. a controller that crashes makes the CLI exit non-zero ------------------------------------------
def test_crashed_controller_fails_the_stage(tmp_path, capsys, monkeypatch):
    from pipeline.sim import tracking
    from pipeline.spec.faults import SolverError

    real = tracking.simulate_law  # the controller kernel's one simulation call

    def flaky(*a, **k):
        if k.get("label", "").startswith("ctc_saturated"):
            raise SolverError("integrator diverged")
        return real(*a, **k)

    monkeypatch.setattr(tracking, "simulate_law", flaky)
    text = EX08.replace("baselines: [toppra, ruckig]", "baselines: []")
    code, err, f, out = _run(tmp_path, text, capsys)
    assert code == 3, err
    assert "stages.track: failed: ctc_saturated: integrator diverged" in err
    s = json.loads((out / "p" / "summary.json").read_text())
    assert s["stages"]["track"]["status"] == "failed" and "ctc_final_error_q" in s["answers"]


# ---- 6. SIGINT / SIGTERM during a run: 130 / 143, nothing half-written, no child left -------------------
@pytest.mark.parametrize("sig, code, group", [("SIGINT", 130, True), ("SIGTERM", 143, False), ("SIGINT", 130, False),
                                              ("SIGTERM", 143, True)])
def test_signal_during_run_leaves_nothing_half_written(tmp_path, sig, code, group):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "D"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "run", "exercise_08", "--out", str(out)], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        lines = []
        while True:  # the first stage line ("    optimal   running")
            line = proc.stdout.readline()
            assert line, "".join(lines) + proc.stderr.read()
            lines.append(line)
            if line.startswith("    "):
                break
        time.sleep(0.3)
        s = getattr(signal, sig)
        os.killpg(proc.pid, s) if group else os.kill(proc.pid, s)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == code, err
    assert "Traceback" not in err
    # no child of the run is left: the session has no process any more (multiprocessing's resource
    # tracker, if one was started, ends once its pipe closes)
    for _ in range(50):
        alive = subprocess.run(["ps", "-o", "pid=,stat=,args=", "-s", str(proc.pid)], capture_output=True,
                               text=True).stdout.strip()
        if not alive:
            break
        time.sleep(0.1)
    assert not alive, f"processes left running: {alive}"
    if out.exists():
        assert not [p.name for p in out.iterdir() if p.name.startswith(".")], list(out.iterdir())
        summary = out / "exercise_08" / "summary.json"
        if summary.exists():  # a complete run finished before the signal: it must equal the committed one
            ref = json.loads((ROOT / "results" / "exercise_08" / "summary.json").read_text())
            assert json.loads(summary.read_text())["answers"] == ref["answers"]


@pytest.mark.parametrize("sig, code, word", [("SIGINT", 130, "interrupted"), ("SIGTERM", 143, "terminated")])
def test_a_signal_that_comes_out_wrapped_is_still_the_interruption(tmp_path, capsys, monkeypatch, sig, code, word):
    # measured: SIGTERM during matplotlib's import (a class body) came out as "RuntimeError: Error
    # calling __set_name__ ...", and the run ended as an internal error (exit 1). Here the signal is
    # recorded as the handler records it, and the exception that reaches the CLI is a wrapper
    import signal

    import pipeline.runner
    from pipeline.util import interrupt

    def wrapped(*a, **k):
        interrupt._pending = getattr(signal, sig)
        raise RuntimeError("Error calling __set_name__ on 'cached_property' instance")

    monkeypatch.setattr(pipeline.runner, "run_problem", wrapped)
    out = tmp_path / "out"
    assert main(["run", "exercise_06", "--out", str(out)]) == code
    err = capsys.readouterr().err
    assert f"{word}; nothing half-written was left behind" in err and "internal error" not in err
    assert not out.exists() or not any(out.iterdir())
    # outside a run's batch loop (e.g. in `pipeline list`) the same holds
    import pipeline.cli

    monkeypatch.setattr(pipeline.cli, "_list", wrapped)
    assert main(["list"]) == code
    err = capsys.readouterr().err
    assert word in err and "internal error" not in err
    # without a signal the wrapper is what it is: an internal error
    monkeypatch.setattr(pipeline.cli, "_list", lambda args: (_ for _ in ()).throw(RuntimeError("a bug")))
    assert main(["list"]) == 1
    assert "internal error: RuntimeError: a bug" in capsys.readouterr().err


def test_interrupted_child_is_recomputed_not_recorded():
    import os
    import signal
    import time

    from pipeline.util.parallel import fork_map

    parent = os.getpid()

    def fn(x):
        if os.getpid() != parent:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)
        return x * x

    assert fork_map(fn, range(6), workers=3) == [x * x for x in range(6)]


# ---- 8. determinism: two in-process runs give bit-identical answers ------------------------------------
@pytest.mark.parametrize("name", ["exercise_08", "exercise_09"])
def test_repeated_runs_are_bit_identical(name):
    from pipeline.loading import load_problem
    from pipeline.runner import run_problem
    from pipeline.util.jsonify import to_json

    runs = [json.dumps(to_json(run_problem(load_problem(name)).answers), sort_keys=True) for _ in range(2)]
    assert runs[0] == runs[1]


# ---- 7. fuzzed problem documents: exit 0, 2 or 3 only, never a traceback, nothing written on 2 ------------
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

FAST = ["exercise_01", "exercise_02", "exercise_03", "exercise_04", "exercise_05", "example_388", "example_389",
        "example_390", "example_391"]
DOCS = {n: yaml.safe_load((PROBLEMS / f"{n}.yaml").read_text()) for n in FAST}
ODD = st.one_of(st.none(), st.booleans(), st.integers(-10 ** 30, 10 ** 30),
                st.sampled_from([0.0, -0.0, 1e308, -1e308, 1e-308, float("inf"), float("-inf"), float("nan")]),
                st.sampled_from(["", "pi/0", "1e400", "45 mm", "100 deg", "-pi", "\u202e\u0000<script>", "é" * 50, ".nan"]),
                st.text(max_size=20), st.lists(st.integers(-3, 3), max_size=4), st.dictionaries(st.text(max_size=5),
                                                                                              st.integers(), max_size=2))


def _paths(doc, prefix=()):
    """Every (container, key) of the document."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield doc, k
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield doc, i
            yield from _paths(v, prefix + (i,))


@st.composite
def mutated(draw):
    import copy

    doc = copy.deepcopy(DOCS[draw(st.sampled_from(FAST))])
    for _ in range(draw(st.integers(1, 3))):
        slots = list(_paths(doc))
        if not slots:
            break
        box, key = draw(st.sampled_from(slots))
        op = draw(st.sampled_from(["drop", "rename", "duplicate", "replace", "replace"]))
        if op == "drop":
            del box[key]
        elif op == "rename" and isinstance(box, dict):
            box[key + "x" if isinstance(key, str) else str(key)] = box.pop(key)
        elif op == "duplicate" and isinstance(box, list):
            box.append(box[key])
        elif op == "duplicate" and isinstance(box, dict):
            box["copy_" + str(key)] = box[key]
        else:
            box[key] = draw(ODD)
    return doc


# random locally (each run explores new documents); fixed in CI ($CI set), so a landing never
# depends on the draw; a document a local run finds goes into a test of its own
@settings(max_examples=40, deadline=None, derandomize=bool(os.environ.get("CI")),
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(doc=mutated())
def test_fuzzed_documents_exit_0_2_or_3(tmp_path_factory, capsys, doc):
    d = tmp_path_factory.mktemp("fuzz")
    f = d / "fuzz.yaml"
    f.write_text(yaml.safe_dump(doc, allow_unicode=True))
    out = d / "out"
    code = main(["run", str(f), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code in (0, 2, 3), err
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 2:
        assert not out.exists(), "nothing may be written for invalid input"
        assert all(ln.startswith(f"{f}: ") for ln in err.splitlines() if ln.strip()), err


# ---- misprint-check arguments are validated like every other number --------------------------------------
EX05 = (PROBLEMS / "exercise_05.yaml").read_text()


@pytest.mark.parametrize("edit, key, pattern", [
    (("args: {q: [0.3, -0.5], m2_probe: 2.0}", "args: {q: [-0.5], m2_probe: 2.0}"), r"chapter\.misprints\[1\]\.args",
     r"q: must be a list of 2 number"),
    (("args: {q: [0.3, -0.5], m2_probe: 2.0}", "args: {q: [0.3, .nan], m2_probe: 2.0}"), r"chapter\.misprints\[1\]\.args",
     r"q: \[1\] must be finite"),
    (("args: {q: [0.3, -0.5], m2_probe: 2.0}", "args: {q: [0.3, -0.5], m2_probe: 0}"), r"chapter\.misprints\[1\]\.args",
     r"m2_probe: must be > 0"),
    (("args: {q: [0.3, -0.5], m2_probe: 2.0}", "args: {q: [0.3, -0.5], m2_probe: abc}"), r"chapter\.misprints\[1\]\.args",
     r"m2_probe: must be a number"),
])
def test_misprint_arguments_are_validated(tmp_path, capsys, edit, key, pattern):
    assert edit[0] in EX05
    _expect_input_error(tmp_path, capsys, EX05.replace(*edit), key, pattern)


def test_misprint_check_needing_robot_parameters_the_problem_lacks(tmp_path, capsys):
    doc = yaml.safe_load(EX05)
    del doc["robot"]
    _expect_input_error(tmp_path, capsys, yaml.safe_dump(doc), r"stages\.analysis\[0\]",
                        r"kind 'control_law' on the robot needs a robot section")
    doc["stages"]["analysis"] = [{"kind": "method_survey"}]
    _expect_input_error(tmp_path, capsys, yaml.safe_dump(doc), r"chapter\.misprints\[0\]",
                        r"check 'ex394_D11' needs the robot parameter\(s\) I1, I2, l1, l2, m1, m2, r1, r2", "r")
    doc = yaml.safe_load(EX05)
    doc["robot"] = {"model": "pendulum", "params": {"m": 1.0, "l": 0.35, "I": 0.07, "c": 0.01, "g": 9.81}}
    doc["stages"]["analysis"] = [{"kind": "method_survey"}]
    code, err, f, out = _run(tmp_path, yaml.safe_dump(doc), capsys, "q")
    assert code == 2 and "chapter.misprints[0]: check 'ex394_D11' needs the robot parameter(s)" in err, err


@pytest.mark.parametrize("text, edit, key", [
    (EX05, ("qd: [0.2, 0.4], qdd_d", "qd: [0.2, 0.4, 0.1], qdd_d"), r"stages\.analysis\[0\]\.qd"),
    (EX05, ("e: [0.01, -0.02]", "e: [0.01]"), r"stages\.analysis\[0\]\.e"),
    (EX395, ('x0: ["pi/2", 0]', 'x0: ["pi/2", 0, 1]'), r"stages\.analysis\[0\]\.x0"),
    (EX395, ("u0: [3.4335]", "u0: [3.4335, 1]"), r"stages\.analysis\[0\]\.u0"),
])
def test_analysis_vectors_on_the_robot_have_its_size(tmp_path, capsys, text, edit, key):
    assert edit[0] in text
    _expect_input_error(tmp_path, capsys, text.replace(*edit), key, r"needs \d value\(s\) for the robot's")


# ---- 5. index files are replaced atomically ----------------------------------------------------------------
def test_index_is_replaced_atomically(tmp_path, monkeypatch):
    import os

    from pipeline.report import render
    from pipeline.report.index import update_index

    (tmp_path / "index.html").write_text("old html")
    (tmp_path / "index.md").write_text("old md")
    seen = []

    def failing_replace(src, dst):
        seen.append((Path(src).name, Path(dst).name))
        assert Path(src).parent == Path(dst).parent and Path(src).read_text()  # complete, beside the target
        raise OSError("disk full")

    monkeypatch.setattr(render.os, "replace", failing_replace)
    with pytest.raises(OSError):
        update_index(tmp_path)
    assert (tmp_path / "index.md").read_text() == "old md" and (tmp_path / "index.html").read_text() == "old html"
    assert sorted(os.listdir(tmp_path)) == ["index.html", "index.md"], "no temporary file is left behind"
    assert seen and seen[0][1] == "index.md"
    monkeypatch.undo()
    update_index(tmp_path)
    assert "<!DOCTYPE html>" in (tmp_path / "index.html").read_text()
