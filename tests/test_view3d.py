"""The 3-D motion view (pipeline/report/view3d.py): scene data, self-containment, and the page in Chromium.

Without a browser: the fragment references nothing outside itself; the poses it carries match
closed forms (a planar 2R chain's joint positions, orientations and tip) and an independent
Pinocchio route (the UR5's and the Panda's meshes placed by ``pin.updateGeometryPlacements`` on
the full URDF model); the meshes are the URDF's collision STL files (triangle counts read from
the binary STL headers); the time grid and the resampling follow their hand-derived formulas.

In headless Chromium (marked ``browser``; Chromium found as in tests/test_browser.py): the page
with a UR5 (meshes) and with a YAML chain (simple shapes) loads without console errors, the view
mounts with WebGL, the URL hash ``#t=...`` selects the frame round((t - t0) / dt), the canvas
draws the arm (many pixels darker than the background and the grid), and two screenshots at
different times differ inside the canvas.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import signal
import struct
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from pipeline.report import view3d
from pipeline.report.view3d import frame_times, resample, run_motions, run_view3d, scene_data, view3d_fragment
from pipeline.robots.chain import ChainRobot
from pipeline.robots.urdf_source import resolve_urdf

UR5 = "example-robot-data:ur_description/urdf/ur5_robot.urdf"
PANDA = "example-robot-data:panda_description/urdf/panda.urdf"
PLANAR_2R = {"links": [{"type": "revolute", "axis": "z", "mass": 1.0, "com": [1, 0, 0], "name": "q1"},
                       {"type": "revolute", "axis": "z", "origin": [1.0, 0, 0], "mass": 1.0, "com": [0.8, 0, 0],
                        "name": "q2"}],
             "ee": [0.8, 0, 0]}
SPATIAL_4 = {"links": [{"type": "revolute", "axis": "z", "mass": 1, "name": "a"},
                       {"type": "revolute", "axis": "y", "origin": [0, 0, 0.4], "mass": 1, "name": "b"},
                       {"type": "revolute", "axis": "y", "origin": [0.5, 0, 0], "mass": 1, "name": "c"},
                       {"type": "prismatic", "axis": "x", "origin": [0.4, 0, 0], "mass": 1, "name": "d"}],
             "gravity": [0, 0, -9.81], "ee": [0.1, 0, 0]}


def _decode(b64: str, shape) -> np.ndarray:
    return np.frombuffer(base64.b64decode(b64), "<f4").reshape(shape).astype(float)


def _data_of(fragment: str) -> dict:
    m = re.search(r'<script type="application/json" id="[^"]+-data">(.*?)</script>', fragment, re.S)
    assert m, "no scene data in the fragment"
    return json.loads(m.group(1))


def _swing(q0, qf, T=1.5, n=40):
    """A rest-to-rest cosine blend from q0 to qf over [0, T]: t (n,), q (n, nq)."""
    t = np.linspace(0.0, T, n)
    s = (1 - np.cos(np.pi * t / T)) / 2
    return t, np.asarray(q0) + np.outer(s, np.asarray(qf) - np.asarray(q0))


@pytest.fixture(scope="module")
def ur5():
    return ChainRobot.from_urdf(UR5, {"ee_frame": "tool0"})


@pytest.fixture(scope="module")
def ur5_motions():
    t, q = _swing([0, -1.57, 0, -1.57, 0, 0], [1.2, -1.0, 1.0, -1.2, 1.0, 0.8])
    s = (1 - np.cos(np.pi * t / t[-1])) / 2
    return [("plan", t, q, 1.0), ("open loop", t, q + 0.3 * np.outer(s, np.ones(6)), 0.3), ("ctc", t, q + 0.05, 0.3)]


@pytest.fixture(scope="module")
def ur5_fragment(ur5, ur5_motions):
    return view3d_fragment(ur5, ur5_motions, urdf=resolve_urdf(UR5), element_id="ur5-view")


# ---- self-contained, and what it carries -----------------------------------------------------
def test_fragment_is_self_contained(ur5_fragment):
    # the markup (script and style bodies removed) loads nothing: no src/href attribute, no <link>
    markup = re.sub(r"(<(script|style)\b[^>]*>).*?(</\2>)", r"\1\3", ur5_fragment, flags=re.S | re.I)
    assert not re.search(r"\b(src|href|srcset|data)\s*=", markup.replace("data-frame", "").replace("data-frames", ""), re.I)
    assert not re.search(r"<link\b|<iframe\b|<img\b|<object\b", markup, re.I)
    # the scripts import no module and name no URL but the XHTML namespace and a three.js
    # deprecation message's forum link (text, never fetched; three's unused loaders take URLs
    # from their caller, and view3d.js calls none)
    assert not re.search(r"""\bimport\s*\(|\bimport\s*[{*'"]""", ur5_fragment)
    assert not re.search(r"Loader\b|\bfetch\s*\(", view3d.static_text("view3d.js"))
    urls = set(re.findall(r"https?://[^\s'\"`)]+", ur5_fragment))
    assert urls <= {"http://www.w3.org/1999/xhtml", "https://discourse.threejs.org/t/updates-to-lighting-in-three-js-r155/53733."}
    assert ur5_fragment.count("<script") == ur5_fragment.count("</script>") == 3
    assert 'id="ur5-view"' in ur5_fragment and "window.View3D.mount(\"ur5-view\")" in ur5_fragment
    assert len(ur5_fragment) < 3_000_000  # the brief's size ceiling for one view


def test_ur5_uses_its_collision_meshes(ur5_fragment):
    data = _data_of(ur5_fragment)
    assert data["source"] == "collision meshes of ur5_robot.urdf"
    folder = resolve_urdf(UR5).parents[1] / "meshes" / "ur5" / "collision"
    # binary STL: an 80-byte header, then the triangle count as uint32 (the file format)
    counts = sorted(struct.unpack("<I", f.read_bytes()[80:84])[0] for f in folder.glob("*.stl"))
    meshes = [s for s in data["shapes"] if s["kind"] == "mesh"]
    assert sorted(s["triangles"] for s in meshes) == counts
    for s in meshes:
        faces = np.frombuffer(base64.b64decode(s["faces"]), "<u2" if s["index_type"] == "uint16" else "<u4")
        n_vert = len(base64.b64decode(s["vertices"])) // 12
        assert faces.size == 3 * s["triangles"] and faces.max() < n_vert


def _mesh_world(data: dict, motion: int, frame: int) -> list[np.ndarray]:
    """World 4x4 of every shape at a frame: body pose (from the data) times the shape's local pose."""
    B, F = data["bodies"], data["frames"]
    m = data["motions"][motion]
    pos, quat = _decode(m["pos"], (F, B, 3)), _decode(m["quat"], (F, B, 4))
    out = []
    for s in data["shapes"]:
        b = s["body"]
        body = pin.XYZQUATToSE3(np.r_[pos[frame, b], quat[frame, b]])
        local = pin.XYZQUATToSE3(np.r_[s["pos"], s["quat"]])
        out.append((body * local).homogeneous)
    return out


@pytest.mark.parametrize("urdf, locked, q", [
    (UR5, None, [0.3, -1.2, 0.9, -0.5, 1.1, -0.7]),
    (PANDA, {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}, [0.2, -0.4, 0.3, -1.9, 0.5, 1.8, 0.9]),
])
def test_mesh_placements_match_pinocchio_geometry(urdf, locked, q):
    """Reference: pin.updateGeometryPlacements on the full URDF model (fingers set to the locked
    value), an independent route from the reduced model's frames the view uses."""
    robot = ChainRobot.from_urdf(urdf, locked_joints=locked)
    path = resolve_urdf(urdf)
    t = np.array([0.0, 1.0])
    data = scene_data(robot, [("plan", t, np.array([q, q], float), 1.0)], urdf=path)
    full = pin.buildModelFromUrdf(str(path))
    geom = pin.buildGeomFromUrdf(full, str(path), pin.GeometryType.COLLISION, package_dirs=view3d.package_dirs(path))
    qfull = pin.neutral(full)
    names = list(robot.model.names[1:])
    for j in range(1, full.njoints):
        name = full.names[j]
        qfull[full.idx_qs[j]] = q[names.index(name)] if name in names else locked[name]
    fd, gd = full.createData(), geom.createData()
    pin.forwardKinematics(full, fd, qfull)
    pin.updateGeometryPlacements(full, fd, geom, gd)
    expected = [gd.oMg[k].homogeneous for k in range(len(geom.geometryObjects))]
    got = _mesh_world(data, 0, 0)
    assert len(got) == len(expected)
    for g, e in zip(got, expected):
        np.testing.assert_allclose(g, e, atol=2e-6)  # float32 poses: ~1e-7 relative on metre-sized arms


def test_planar_2r_poses_match_closed_form():
    """Reference: the 2R forward kinematics by hand, joint 2 at (cos q1, sin q1), the tip at
    (cos q1 + 0.8 cos(q1 + q2), sin q1 + 0.8 sin(q1 + q2)), link orientations about z."""
    robot = ChainRobot.from_spec(PLANAR_2R)
    t, q = _swing([0.0, 0.0], [1.4, -2.0], T=1.0, n=25)
    data = scene_data(robot, [("plan", t, q, 1.0)])
    F, B = data["frames"], data["bodies"]
    assert data["source"] == "simple link shapes" and F == 61  # 30 frames per second, at least 61
    times = data["t0"] + data["dt"] * np.arange(F)
    qs = resample(t, q, times)
    pos, quat = _decode(data["motions"][0]["pos"], (F, B, 3)), _decode(data["motions"][0]["quat"], (F, B, 4))
    ee = _decode(data["motions"][0]["ee"], (F, 3))
    q1, q12 = qs[:, 0], qs[:, 0] + qs[:, 1]
    np.testing.assert_allclose(pos[:, 2, :2], np.c_[np.cos(q1), np.sin(q1)], atol=1e-6)
    np.testing.assert_allclose(ee[:, :2], np.c_[np.cos(q1) + 0.8 * np.cos(q12), np.sin(q1) + 0.8 * np.sin(q12)], atol=1e-6)
    np.testing.assert_allclose(ee[:, 2], 0.0, atol=1e-7)
    # body 2 (joint q2) is rotated by q1 + q2 about z: quaternion (0, 0, sin(a/2), cos(a/2))
    np.testing.assert_allclose(quat[:, 2], np.c_[np.zeros((F, 2)), np.sin(q12 / 2), np.cos(q12 / 2)], atol=1e-6)
    assert data["up"] == pytest.approx([0, 1, 0])  # against the default gravity (0, -9.81, 0)
    assert data["speed"] == pytest.approx(1 / 3)  # 1 s of motion plays in 3 s


def test_simple_shapes_join_the_joints():
    """A cylinder per link, from each joint origin to the next (lengths = the spec's offsets)."""
    data = scene_data(ChainRobot.from_spec(SPATIAL_4), [("plan", np.array([0.0, 1.0]), np.zeros((2, 4)), 1.0)])
    lengths = sorted(s["length"] for s in data["shapes"] if s["kind"] == "cylinder")
    assert lengths == pytest.approx([0.1, 0.4, 0.4, 0.5], abs=1e-12)
    assert sum(s["kind"] == "sphere" for s in data["shapes"]) == 4


def test_frame_times_and_resampling():
    # hand-derived: 2.5 s at 30 frames/s gives 76 instants, both ends included; 0.4 s gives 13,
    # raised to the minimum of 61
    assert frame_times([("a", np.array([0.0, 2.5]), np.zeros((2, 1)), 1.0)]) == pytest.approx(np.linspace(0, 2.5, 76))
    assert frame_times([("a", np.array([0.1, 0.5]), np.zeros((2, 1)), 1.0)]) == pytest.approx(np.linspace(0.1, 0.5, 61))
    # a long motion is capped at 300 frames; the grid spans every motion
    ft = frame_times([("a", np.array([0.0, 20.0]), np.zeros((2, 1)), 1.0), ("b", np.array([0.5, 30.0]), np.zeros((2, 1)), 1.0)])
    assert len(ft) == 300 and ft[0] == 0.0 and ft[-1] == 30.0
    # linear interpolation is exact for a linear motion, a repeated break sample included;
    # outside its span a motion holds its end values
    t = np.array([0.0, 0.5, 0.5, 1.0])
    q = np.c_[2 * t, -t]
    times = np.array([0.0, 0.25, 0.5, 0.9, 1.2])
    np.testing.assert_allclose(resample(t, q, times), np.c_[2 * np.minimum(times, 1), -np.minimum(times, 1)], atol=1e-15)
    # a diverged run (NaN from t = 0.75 on) is held at its last finite sample, t = 0.5
    t = np.array([0.0, 0.5, 0.75, 1.0])
    q = np.c_[2 * t, -t]
    q[2:] = np.nan
    np.testing.assert_allclose(resample(t, q, times), np.c_[2 * np.minimum(times, 0.5), -np.minimum(times, 0.5)], atol=1e-15)


def test_labels_cannot_break_out_of_the_script():
    robot = ChainRobot.from_spec(PLANAR_2R)
    t = np.array([0.0, 1.0])
    evil = "</script><script>alert(1)</script> & <b>"
    frag = view3d_fragment(robot, [(evil, t, np.zeros((2, 2)), 1.0)])
    assert evil not in frag and "alert(1)</script>" not in frag
    assert _data_of(frag)["motions"][0]["label"] == evil  # the JSON still reads back the label


def test_bad_motions_are_refused():
    robot = ChainRobot.from_spec(PLANAR_2R)
    with pytest.raises(ValueError, match="no motion"):
        scene_data(robot, [])
    with pytest.raises(ValueError, match=r"q must be \(N, 2\)"):
        scene_data(robot, [("plan", np.array([0.0, 1.0]), np.zeros((2, 3)), 1.0)])


def test_missing_meshes_fall_back_to_simple_shapes(tmp_path):
    text = resolve_urdf(UR5).read_text().replace("package://example-robot-data/robots/", "package://nowhere/")
    urdf = tmp_path / "ur5_no_meshes.urdf"
    urdf.write_text(text)
    robot = ChainRobot.from_urdf(str(urdf), {"ee_frame": "tool0"})
    data = scene_data(robot, [("plan", np.array([0.0, 1.0]), np.zeros((2, 6)), 1.0)], urdf=urdf)
    assert data["source"] == "simple link shapes"


def _run_with(robot, trajectories: dict, spec=None, plant=None):
    """A stand-in for a finished Run: stages with ok results holding Trajectory-like records."""
    stages = {name: SimpleNamespace(ok=True, trajectories=tr) for name, tr in trajectories.items()}
    return SimpleNamespace(stages=stages, problem=SimpleNamespace(robot=robot, plant=plant or robot,
                                                                  spec=spec or SimpleNamespace(robot=None),
                                                                  path="<dict>"))


def test_run_motions_pick_plan_replay_and_first_tracked_run():
    robot = ChainRobot.from_spec(PLANAR_2R)
    t = np.linspace(0, 1, 5)
    tr = lambda c, label="": SimpleNamespace(t=t, q=np.full((5, 2), c), label=label)
    runs = {"optimal": {"plan": tr(0.0)}, "replay": {"open_loop": tr(1.0)},
            "track": {"ctc": tr(2.0, "computed torque"), "pd": tr(3.0)}}
    heavier = ChainRobot.from_spec(PLANAR_2R, {"mass_scale": 1.1})
    run = _run_with(robot, runs, plant=heavier)
    motions = run_motions(run)
    assert [m[0] for m in motions] == ["plan", "open-loop replay on the perturbed plant",
                                       "run tracked by computed torque on the perturbed plant"]
    # the stages' own plant setting, or an empty perturbation (plant = model), says nominal
    nominal = SimpleNamespace(robot=None, stages=SimpleNamespace(replay=SimpleNamespace(plant="nominal"),
                                                                 track=SimpleNamespace(plant="perturbed")))
    labels = [m[0] for m in run_motions(_run_with(robot, runs, spec=nominal, plant=heavier))]
    assert labels[1:] == ["open-loop replay on the nominal model", "run tracked by computed torque on the perturbed plant"]
    labels = [m[0] for m in run_motions(_run_with(robot, runs))]
    assert labels[1:] == ["open-loop replay on the nominal model", "run tracked by computed torque on the nominal model"]
    # a ghost that is not finite from its first sample is left out; the others stay
    bad = {**runs, "replay": {"open_loop": SimpleNamespace(t=t, q=np.full((5, 2), np.nan), label="")}}
    assert [m[0] for m in run_motions(_run_with(robot, bad, plant=heavier))] == [
        "plan", "run tracked by computed torque on the perturbed plant"]
    assert [m[3] for m in motions] == [1.0, 0.3, 0.3]
    assert [float(m[2][0, 0]) for m in motions] == [0.0, 1.0, 2.0]
    assert run_view3d(run) is not None
    assert run_view3d(_run_with(robot, {"replay": {"open_loop": tr(1.0)}})) is None  # no plan: no view
    assert run_view3d(_run_with(object(), {"optimal": {"plan": tr(0.0)}})) is None  # not a chain robot


def test_problem_urdf_resolves_example_robot_data():
    spec = SimpleNamespace(robot=SimpleNamespace(model="urdf", urdf=UR5))
    assert view3d.problem_urdf(SimpleNamespace(spec=spec, path="/x/p.yaml")) == resolve_urdf(UR5)
    chain = SimpleNamespace(robot=SimpleNamespace(model="chain", urdf=None))
    assert view3d.problem_urdf(SimpleNamespace(spec=chain, path="/x/p.yaml")) is None


# ---- in Chromium ------------------------------------------------------------------------------
def _find_chromium() -> str | None:
    for cand in (os.environ.get("CHROMIUM"), shutil.which("chromium"), "/usr/bin/chromium"):
        if cand and Path(cand).is_file() and os.access(cand, os.X_OK):
            return cand
    return None


# as tests/test_browser.py, plus SwiftShader for WebGL without a GPU (Chromium >= 13x no longer
# falls back to it silently; the flag opts in for this trusted, local content)
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--disable-extensions",
         "--hide-scrollbars", "--mute-audio", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
         "--enable-logging=stderr", "--v=0"]
WINDOW = (900, 700)
BACKGROUND = (246, 247, 249)  # scene.background 0xf6f7f9 in view3d.js
CANVAS = (slice(30, 470), slice(30, 870))  # rows, columns well inside the 480 px high canvas box
_MISSING = "headless Chromium not found (looked at $CHROMIUM, `chromium` on PATH, /usr/bin/chromium)"
browser = pytest.mark.skipif(_find_chromium() is None and not os.environ.get("CI"), reason=_MISSING)


def _chromium(tmp: Path, *args: str) -> subprocess.CompletedProcess:
    exe = _find_chromium()
    if exe is None:  # only in CI (see the skipif): there the view must be seen rendering
        pytest.fail(_MISSING, pytrace=False)
    home = Path(os.fspath(tmp)) / f"home{len(list(tmp.glob('home*')))}"
    (home / "profile").mkdir(parents=True)
    env = dict(os.environ, HOME=str(home), XDG_CONFIG_HOME=str(home / ".config"), XDG_CACHE_HOME=str(home / ".cache"))
    cmd = [exe, *FLAGS, f"--window-size={WINDOW[0]},{WINDOW[1]}", f"--user-data-dir={home / 'profile'}", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=90)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # the process group this call started, nothing else
        proc.communicate()
        pytest.fail(f"Chromium did not finish within 90 s: {' '.join(cmd)}")
    assert proc.returncode == 0, f"Chromium exited {proc.returncode}:\n{err[-3000:]}"
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def _page(tmp: Path, fragment: str, name: str) -> Path:
    page = tmp / f"{name}.html"
    page.write_text('<!doctype html><html lang="en"><head><meta charset="utf-8"><title>3-D view</title></head>'
                    f'<body style="margin: 8px">{fragment}</body></html>', encoding="utf-8")
    return page


def _console_errors(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ":CONSOLE" in ln and re.search(r"uncaught|error|failed", ln, re.I)]


def _shot(tmp: Path, page: Path, t: float) -> np.ndarray:
    from PIL import Image

    png = tmp / f"{page.stem}-{t:g}.png"
    res = _chromium(tmp, f"--screenshot={png}", f"{page.as_uri()}#t={t:g}")
    assert not _console_errors(res.stderr), "\n".join(_console_errors(res.stderr))
    with Image.open(png) as im:
        return np.asarray(im.convert("RGB"), dtype=int)


def _check_view(tmp: Path, fragment: str, name: str, t_a: float, t_b: float) -> None:
    data = _data_of(fragment)
    page = _page(tmp, fragment, name)
    dom = _chromium(tmp, "--virtual-time-budget=5000", "--dump-dom", f"{page.as_uri()}#t={t_b:g}")
    root = re.search(r'<div class="view3d" id="[^"]+"([^>]*)>', dom.stdout)
    assert root, f"{name}: the view's <div> is missing from the DOM:\n{dom.stdout[:500]}"
    attrs = dict(re.findall(r'data-([a-z]+)="([^"]*)"', root.group(1)))
    assert attrs.get("state") == "ready", f"{name}: view not mounted (state {attrs.get('state')!r}): {dom.stderr[-2000:]}"
    expected = min(round((t_b - data["t0"]) / data["dt"]), data["frames"] - 1)  # the hash selects this frame
    assert int(attrs["frame"]) == expected
    assert not _console_errors(dom.stderr), "\n".join(_console_errors(dom.stderr))
    a, b = _shot(tmp, page, t_a), _shot(tmp, page, t_b)
    for img in (a, b):
        canvas = img[CANVAS]
        lum = canvas @ np.array([0.299, 0.587, 0.114])
        # the arm: shaded surfaces darker than the background (247) and the grid lines (>= 190)
        assert np.count_nonzero(lum < 170) > 0.01 * lum.size, f"{name}: the canvas shows no arm"
        assert np.count_nonzero(np.abs(canvas - BACKGROUND).max(axis=2) > 3) < 0.9 * lum.size
    moved = np.count_nonzero(np.abs(a[CANVAS] - b[CANVAS]).max(axis=2) > 16)
    assert moved > 0.002 * a[CANVAS][..., 0].size, f"{name}: t={t_a} and t={t_b} look the same ({moved} pixels differ)"


@pytest.mark.browser
@browser
def test_ur5_view_renders_and_moves_in_chromium(tmp_path, ur5_fragment):
    _check_view(tmp_path, ur5_fragment, "ur5", 0.0, 1.2)


@pytest.mark.browser
@browser
def test_chain_view_renders_and_moves_in_chromium(tmp_path):
    robot = ChainRobot.from_spec(SPATIAL_4)
    t, q = _swing([0, 0, 0, 0], [2.5, -0.8, 1.2, 0.2], T=2.0, n=30)
    frag = view3d_fragment(robot, [("plan", t, q, 1.0), ("open loop", t, q * 1.1, 0.3)])
    _check_view(tmp_path, frag, "chain", 0.0, 1.7)
