"""A 3-D view of a chain/URDF robot's motion for report.html: a self-contained HTML fragment.

The arm is drawn with the URDF's meshes when they can be read (the collision meshes, coarse and
small: ~5 000 triangles for the UR5, ~2 600 for the Panda in example-robot-data, against 94 000 and
135 000 in their visual meshes, which also take 2-3 s to parse; the visual ones when a URDF has
no collision meshes), else with simple link shapes (a sphere per joint, a cylinder from each joint origin to the next). Each
motion (the plan, the open-loop replay, a tracked run ...) is one copy of the arm; all but the
first are usually translucent ghosts. The world pose of every body at every frame is computed
here with Pinocchio's forward kinematics, so the page only sets transforms.

The fragment inlines three.js r160 (``static/three.module.min.js``, MIT, from the npm package
``three@0.160.0``) and its OrbitControls, turned into classic scripts (no ES module loading, which
``file://`` pages cannot do), so report.html stays one offline file. In the page: a Play/Pause
button, a slider to scrub, the time shown; ``window.view3d.setTime(t)`` and the URL hash
``#t=<seconds>`` set the time; the root ``<div>`` carries ``data-frame`` (the frame shown).
"""

from __future__ import annotations

import base64
import html
import itertools
import json
import math
import os
import re
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Sequence

import numpy as np
import pinocchio as pin

from pipeline.robots.chain import ChainRobot
from pipeline.robots.urdf_source import PREFIX, resolve_urdf, robots_folder
from pipeline.spec.faults import ModelError

Motion = tuple[str, np.ndarray, np.ndarray, float]  # (label, t (N,) s, q (N, nq), opacity in (0, 1])
FPS, MIN_FRAMES, MAX_FRAMES = 30.0, 61, 300  # frames per second of motion time, within these bounds
MIN_PLAYBACK = 3.0                   # s: a shorter motion plays slowed down to last this long
MAX_TRIANGLES = 60_000               # mesh budget (~1 MB of base64): above it, the next mesh set or simple shapes
COLORS = (0x9aa7b4, 0xd62728, 0x1f77b4, 0x2ca02c, 0x9467bd, 0xff7f0e)  # solid arm, then the ghosts' tints
_ids = itertools.count(1)


@dataclass
class Scene:
    """The arm's geometry: rigid bodies (Pinocchio frames) and the shapes fixed to them.

    ``bodies``: frame ids of ``robot.model``; ``shapes``: dicts with ``body`` (index into
    ``bodies``), ``pos`` (3,) and ``quat`` (x, y, z, w) in the body frame, and the geometry
    (``kind`` mesh / box / sphere / cylinder with its sizes in metres)."""

    bodies: list[int] = field(default_factory=list)
    shapes: list[dict] = field(default_factory=list)
    source: str = ""

    def body(self, frame_id: int) -> int:
        if frame_id not in self.bodies:
            self.bodies.append(frame_id)
        return self.bodies.index(frame_id)


# ---- the vendored JavaScript ------------------------------------------------------------------
def static_text(name: str) -> str:
    return (resources.files("pipeline.report") / "static" / name).read_text(encoding="utf-8")


@lru_cache(maxsize=1)
def library_js() -> str:
    """three.js and OrbitControls as one classic script defining ``window.View3D``, plus view3d.js.

    The module build ends with one ``export{a as B, ...}`` and imports nothing; it becomes the
    body of a function returning ``{B: a, ...}``. OrbitControls' ``import {...} from 'three'``
    becomes a destructuring of that object."""
    three = static_text("three.module.min.js")
    m = re.search(r"export\{([^{}]*)\};?\s*$", three)
    if m is None or "import" in three[:200] or "import.meta" in three:
        raise RuntimeError("static/three.module.min.js: not the expected three.js module build")
    names = []
    for item in m.group(1).split(","):
        local, _, public = item.strip().partition(" as ")
        names.append(f"{public or local}:{local}")
    orbit = static_text("OrbitControls.js")
    imp = re.search(r"import\s*\{([^}]*)\}\s*from\s*'three';", orbit)
    if imp is None:
        raise RuntimeError("static/OrbitControls.js: not the expected three.js example module")
    orbit = orbit[:imp.start()] + "const {" + imp.group(1) + "} = THREE;" + orbit[imp.end():]
    orbit = orbit.replace("export { OrbitControls };", "return OrbitControls;")
    lib = ("window.View3D = window.View3D || (function () {\nvar THREE = (function () {\n\"use strict\";\n"
           + three[:m.start()] + "\nreturn {" + ",".join(names) + "};\n})();\n"
           "var OrbitControls = (function (THREE) {\n\"use strict\";\n" + orbit + "\n})(THREE);\n"
           "return {THREE: THREE, OrbitControls: OrbitControls};\n})();\n")
    return lib + static_text("view3d.js")


# ---- geometry ---------------------------------------------------------------------------------
def _b64(a: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _pose(M: pin.SE3) -> dict:
    q = pin.Quaternion(M.rotation).coeffs()  # (x, y, z, w), three.js' order
    return {"pos": [round(float(v), 6) for v in M.translation], "quat": [round(float(v), 7) for v in q]}


def _mesh_shape(geom, scale: np.ndarray) -> dict | None:
    """Vertices (V, 3) float32 and triangles (F, 3) of a coal mesh / primitive, or None."""
    name = type(geom).__name__
    if hasattr(geom, "num_tris") and geom.num_tris > 0:
        v = np.asarray(geom.vertices(), float) * scale
        tris = [geom.tri_indices(i) for i in range(geom.num_tris)]
        f = np.array([[t[0], t[1], t[2]] for t in tris], np.int64)
        dtype = "<u2" if len(v) < 65536 else "<u4"
        return {"kind": "mesh", "vertices": _b64(v, "<f4"), "faces": _b64(f, dtype),
                "index_type": "uint16" if dtype == "<u2" else "uint32", "triangles": len(f)}
    if name == "Box":
        return {"kind": "box", "size": [float(2 * h) for h in geom.halfSide * scale]}
    if name == "Sphere":
        return {"kind": "sphere", "radius": float(geom.radius * scale[0])}
    if name in ("Cylinder", "Capsule"):
        return {"kind": "cylinder", "radius": float(geom.radius * scale[0]),
                "length": float(2 * geom.halfLength * scale[2] + (2 * geom.radius if name == "Capsule" else 0))}
    return None


def package_dirs(urdf: Path) -> list[str]:
    """Where ``package://`` mesh URIs may resolve: example-robot-data's share folder (its URDFs
    say ``package://example-robot-data/robots/...``) and the URDF's own folder and parents."""
    out = [str(p) for p in list(urdf.resolve().parents)[:3]]
    try:
        out.insert(0, str(robots_folder().parent.parent))
    except ModelError:
        pass
    return out


def mesh_scene(robot: ChainRobot, urdf: str | os.PathLike, max_triangles: int = MAX_TRIANGLES) -> Scene | None:
    """The URDF's meshes attached to the frames of ``robot.model`` (which may be a reduced model:
    a geometry is placed relative to its link's frame, which a locked joint keeps); None if the
    meshes cannot be read or every set exceeds ``max_triangles``. Collision meshes first (see the
    module docstring), the visual ones if there are none."""
    path = Path(urdf)
    try:
        full = pin.buildModelFromUrdf(str(path))
    except Exception:  # pinocchio raises ValueError/RuntimeError with its message
        return None
    for kind, label in ((pin.GeometryType.COLLISION, "collision"), (pin.GeometryType.VISUAL, "visual")):
        try:
            gm = pin.buildGeomFromUrdf(full, str(path), kind, package_dirs=package_dirs(path))
        except Exception:  # a mesh file missing or unreadable: try the other set, then simple shapes
            continue
        objs = [o for o in gm.geometryObjects if robot.model.existFrame(full.frames[o.parentFrame].name)]
        if not objs or sum(getattr(o.geometry, "num_tris", 0) for o in objs) > max_triangles:
            continue
        scene = Scene(source=f"{label} meshes of {path.name}")
        for o in objs:
            shape = _mesh_shape(o.geometry, np.asarray(o.meshScale, float))
            if shape is None:
                continue
            frame = full.frames[o.parentFrame]
            local = frame.placement.inverse() * o.placement  # geometry in its link frame
            shape.update(body=scene.body(robot.model.getFrameId(frame.name)), **_pose(local))
            scene.shapes.append(shape)
        if scene.shapes:
            return scene
    return None


def _segment(a: np.ndarray, b: np.ndarray, radius: float) -> dict | None:
    """A cylinder from a to b (3,), in the frame both are given in; None if they coincide."""
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return None
    R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), d / length).matrix()
    return {"kind": "cylinder", "radius": radius, "length": length, **_pose(pin.SE3(R, (a + b) / 2))}


def simple_scene(robot: ChainRobot) -> Scene:
    """A sphere at each joint, a cylinder from each joint origin to its children's (and to the
    end-effector), a box at the base; sizes scaled to the arm's reach."""
    model = robot.model
    ee = model.frames[robot.ee_frame]
    offsets = [np.asarray(model.jointPlacements[j].translation) for j in range(1, model.njoints)]
    reach = sum(float(np.linalg.norm(o)) for o in offsets) + float(np.linalg.norm(ee.placement.translation))
    r = 0.035 * (reach if reach > 0 else 1.0)
    scene = Scene(source="simple link shapes")
    joint_frame = {0: 0}  # joint -> its JOINT frame (placed at the joint, identity placement)
    for fid, f in enumerate(model.frames):
        if f.type == pin.FrameType.JOINT:
            joint_frame.setdefault(f.parentJoint, fid)
    scene.shapes.append({"kind": "box", "size": [3 * r] * 3, "body": scene.body(0), **_pose(pin.SE3.Identity())})
    for j in range(model.njoints):
        ends = [np.asarray(model.jointPlacements[c].translation) for c in range(1, model.njoints) if model.parents[c] == j]
        if ee.parentJoint == j:
            ends.append(np.asarray(ee.placement.translation))
        if j not in joint_frame:  # no frame of its own: skip its shapes rather than draw them in the wrong place
            continue
        body = scene.body(joint_frame[j])
        if j > 0:
            scene.shapes.append({"kind": "sphere", "radius": 1.4 * r, "body": body, **_pose(pin.SE3.Identity())})
        for end in ends:
            seg = _segment(np.zeros(3), end, r)
            if seg is not None:
                scene.shapes.append({**seg, "body": body})
    return scene


# ---- motion -----------------------------------------------------------------------------------
def frame_times(motions: Sequence[Motion], fps: float = FPS, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """The common frame instants (F,) of all motions: ``fps`` per second of motion time, both
    ends included, at least ``MIN_FRAMES`` (a short motion is played slowed down) and at most
    ``max_frames``."""
    lo = min(float(np.asarray(m[1])[0]) for m in motions)
    hi = max(float(np.asarray(m[1])[-1]) for m in motions)
    n = int(min(max(math.ceil((hi - lo) * fps) + 1, MIN_FRAMES), max_frames)) if hi > lo else 1
    return np.linspace(lo, hi, n)


def resample(t: np.ndarray, q: np.ndarray, times: np.ndarray) -> np.ndarray:
    """q (N, nq) sampled at t (N,) linearly interpolated at ``times`` (F,), held at the ends: (F, nq).
    A break listed twice in t (the values just before and after) is harmless: q is continuous.
    A run that diverged (a non-finite sample) is shown up to its last finite sample, then held."""
    t, q = np.asarray(t, float), np.asarray(q, float)
    bad = ~np.all(np.isfinite(q), axis=1) | ~np.isfinite(t)
    if bad.any():
        keep = int(np.argmax(bad))
        if keep == 0:
            raise ValueError("view3d: a motion starts with a non-finite sample")
        t, q = t[:keep], q[:keep]
    return np.column_stack([np.interp(times, t, q[:, i]) for i in range(q.shape[1])])


def poses(robot: ChainRobot, scene: Scene, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World positions (F, B, 3), quaternions (F, B, 4) (x, y, z, w) of the scene's bodies, and
    the end-effector path (F, 3), at the configurations qs (F, nq); forward kinematics per frame."""
    model, data = robot.model, robot.model.createData()
    F, B = len(qs), len(scene.bodies)
    pos, quat, ee = np.zeros((F, B, 3)), np.zeros((F, B, 4)), np.zeros((F, 3))
    for k, q in enumerate(qs):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        for b, fid in enumerate(scene.bodies):
            M = data.oMf[fid]
            pos[k, b] = M.translation
            quat[k, b] = pin.Quaternion(M.rotation).coeffs()
        ee[k] = data.oMf[robot.ee_frame].translation
    return pos, quat, ee


def view_axes(robot: ChainRobot) -> tuple[np.ndarray, np.ndarray]:
    """(up, camera direction), unit (3,): up against gravity (z without gravity); a planar arm is
    seen from +z, its plane's normal, slightly from above; a spatial one obliquely from above."""
    g = robot.gravity
    up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
    if robot.planar:
        n = np.array([0.0, 0.0, 1.0])
        side = np.cross(up, n)
        d = n + 0.35 * up + 0.25 * side
    else:
        h1 = np.array([1.0, 0.0, 0.0]) - up[0] * up
        if np.linalg.norm(h1) < 1e-6:
            h1 = np.array([0.0, 1.0, 0.0]) - up[1] * up
        h1 /= np.linalg.norm(h1)
        d = 1.0 * h1 + 0.9 * np.cross(up, h1) + 0.6 * up
    return up, d / np.linalg.norm(d)


# ---- the fragment -----------------------------------------------------------------------------
def scene_data(robot: ChainRobot, motions: Sequence[Motion], urdf: str | os.PathLike | None = None) -> dict:
    """The JSON-ready description the page draws: shapes, bodies, per-motion poses per frame."""
    if not motions:
        raise ValueError("view3d: no motion to show")
    scene = (mesh_scene(robot, urdf) if urdf is not None else None) or simple_scene(robot)
    times = frame_times(motions)
    out = []
    for k, (label, t, q, opacity) in enumerate(motions):
        q = np.asarray(q, float)
        if q.ndim != 2 or q.shape[1] != robot.nq or len(q) != len(t):
            raise ValueError(f"view3d: motion {label!r}: q must be (N, {robot.nq}) with N = len(t)")
        pos, quat, ee = poses(robot, scene, resample(t, q, times))
        out.append({"label": str(label), "opacity": float(opacity), "color": COLORS[k % len(COLORS)],
                    "pos": _b64(pos, "<f4"), "quat": _b64(quat, "<f4"), "ee": _b64(ee, "<f4")})
    up, cam = view_axes(robot)
    dt = float(times[1] - times[0]) if len(times) > 1 else 1.0
    speed = min(1.0, float(times[-1] - times[0]) / MIN_PLAYBACK)
    return {"robot": robot.name, "source": scene.source, "frames": len(times), "t0": float(times[0]), "dt": dt,
            "speed": speed if speed > 0 else 1.0,
            "up": up.tolist(), "camera_dir": cam.tolist(), "bodies": len(scene.bodies),
            "shapes": scene.shapes, "motions": out}


_STYLE = """<style>
.view3d { margin: 1em 0; }
.view3d-canvas { width: 100%; height: 480px; border: 1px solid #d5dadf; border-radius: 4px; overflow: hidden; }
.view3d-controls { display: flex; align-items: center; gap: 0.8em; margin: 0.4em 0; }
.view3d-scrub { flex: 1; min-width: 0; }
.view3d-time { font-variant-numeric: tabular-nums; white-space: nowrap; }
.view3d-legend { list-style: none; padding: 0; margin: 0.2em 0; display: flex; flex-wrap: wrap; gap: 1.2em; font-size: 0.9em; }
.view3d-swatch { display: inline-block; width: 0.9em; height: 0.9em; margin-right: 0.35em; vertical-align: -0.1em; border-radius: 2px; }
</style>
"""


def _json_script(obj) -> str:
    """JSON for a <script> element: no '<', '>' or '&' (they could close the element)."""
    text = json.dumps(obj, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def view3d_fragment(robot: ChainRobot, motions: Sequence[Motion], urdf: str | os.PathLike | None = None,
                    element_id: str | None = None) -> str:
    """A self-contained HTML fragment that shows ``motions`` of ``robot`` in 3-D.

    Parameters
    ----------
    robot : ChainRobot (a YAML chain or a URDF; its ``model`` gives the kinematics).
    motions : [(label, t (N,) s, q (N, nq) rad or m, opacity)], drawn in this order; the first is
        usually the plan (opacity 1), the others ghosts (opacity ~0.3) tinted by their order.
        They are resampled on one frame grid (30 per second of motion, 61 to 300 frames) and
        hold their last pose after they end. Play runs in real time, slowed down for a motion
        shorter than 3 s so that it lasts 3 s.
    urdf : the URDF file the robot was built from, for its meshes (None: simple link shapes).
    element_id : the id of the root <div> (default ``view3d-<n>``, unique in this process).

    Returns
    -------
    str : a <div> with the canvas and its controls, a <style>, the scene data as JSON, and an
    inline <script> with three.js; no external resources.
    """
    return fragment_html(scene_data(robot, motions, urdf), element_id)


def fragment_html(data: dict, element_id: str | None = None) -> str:
    """The fragment of :func:`view3d_fragment` for scene data already computed (:func:`scene_data`)."""
    element_id = element_id or f"view3d-{next(_ids)}"
    eid = html.escape(element_id, quote=True)
    caption = f"{data['robot']}: {data['source']}; drag to rotate, scroll to zoom, right-drag to pan"
    return (f'<div class="view3d" id="{eid}" data-frame="0" data-frames="{data["frames"]}">\n'
            f'<div class="view3d-canvas"></div>\n'
            f'<div class="view3d-controls"><button type="button" class="view3d-play">Play</button>'
            f'<input type="range" class="view3d-scrub" min="0" max="{data["frames"] - 1}" step="1" value="0" '
            f'aria-label="time"><span class="view3d-time"></span></div>\n'
            f'<ul class="view3d-legend"></ul>\n<p class="view3d-caption">{html.escape(caption)}</p>\n</div>\n'
            + _STYLE
            + f'<script type="application/json" id="{eid}-data">{_json_script(data)}</script>\n'
            + "<script>\n" + library_js() + "\n</script>\n"
            + f"<script>window.View3D.mount({_json_script(element_id)});</script>\n")


# ---- from a run -------------------------------------------------------------------------------
def problem_urdf(problem) -> Path | None:
    """The URDF file a loaded problem's robot was built from, or None (a YAML chain, a textbook
    model, or a file that no longer resolves)."""
    spec = getattr(problem.spec, "robot", None)
    if spec is None or spec.model != "urdf" or not spec.urdf:
        return None
    base = None if spec.urdf.startswith(PREFIX) else Path(str(problem.path)).parent
    try:
        return resolve_urdf(spec.urdf, base)
    except ModelError:
        return None


def _finite_start(q) -> bool:
    q = np.asarray(q, float)
    return q.ndim == 2 and len(q) > 0 and bool(np.all(np.isfinite(q[0])))


def _plant_word(run, stage: str) -> str:
    """'the perturbed plant' or 'the nominal model', as the stage's settings choose (the problem's
    perturbation may be empty: then the plant is the model itself)."""
    spec = getattr(getattr(getattr(run.problem.spec, "stages", None), stage, None), "plant", "perturbed")
    p = run.problem
    same = p.plant is None or p.robot is None or p.plant.describe() == p.robot.describe()
    return "the perturbed plant" if spec == "perturbed" and not same else "the nominal model"


def run_motions(run, ghost_opacity: float = 0.3) -> list[Motion]:
    """The plan (solid), the open-loop replay and the first tracked run (ghosts) of a finished run.
    A ghost whose first sample is not finite (a run that failed at once) is left out."""
    res = {k: v for k, v in run.stages.items() if v is not None and v.ok}
    out: list[Motion] = []
    for name in ("optimal", "reference"):
        if name in res and "plan" in res[name].trajectories:
            tr = res[name].trajectories["plan"]
            out.append(("plan", tr.t, tr.q, 1.0))
            break
    if "replay" in res and "open_loop" in res["replay"].trajectories:
        tr = res["replay"].trajectories["open_loop"]
        if _finite_start(tr.q):
            out.append((f"open-loop replay on {_plant_word(run, 'replay')}", tr.t, tr.q, ghost_opacity))
    if "track" in res and res["track"].trajectories:
        name, tr = next(iter(res["track"].trajectories.items()))
        if _finite_start(tr.q):
            out.append((f"run tracked by {tr.label or name} on {_plant_word(run, 'track')}", tr.t, tr.q, ghost_opacity))
    return out


def run_view3d(run) -> str | None:
    """The 3-D view of a run's plan, replay and first tracked run; None unless the robot is a
    ChainRobot (YAML chain or URDF) and the run has a plan."""
    robot = run.problem.robot
    if not isinstance(robot, ChainRobot):
        return None
    motions = run_motions(run)
    if not motions or motions[0][0] != "plan":
        return None
    return view3d_fragment(robot, motions, urdf=problem_urdf(run.problem), element_id=ELEMENT_ID)


ELEMENT_ID = "view3d-motion"  # the view's root <div> in report.html (its section is #view3d)


@dataclass(frozen=True)
class RunView:
    """The report's 3-D view of one run: the HTML fragment (None when there is none) and the
    sentence the report prints, built from the run: what the view shows, or why it is absent."""

    fragment: str | None
    sentence: str


def _no_plan_reason(run) -> str:
    opt, ref = run.stages.get("optimal"), run.stages.get("reference")
    if opt is not None and not opt.ok:
        return "the optimal stage failed"
    if ref is not None and not ref.ok:
        return "the reference stage failed"
    return "no plan stage ran"


def run_view(run) -> RunView | None:
    """The 3-D view of ``run`` and its sentence; None for a problem without a robot model."""
    robot = run.problem.robot
    if robot is None:
        return None
    if not isinstance(robot, ChainRobot):
        model = getattr(getattr(run.problem.spec, "robot", None), "model", None) or type(robot).__name__
        return RunView(None, f"No 3-D view of the motion: the robot is the closed-form model '{model}', "
                             "which has no kinematic chain to draw (a robot given as 'model: chain' or "
                             "'model: urdf' is shown moving).")
    motions = run_motions(run)
    if not motions or motions[0][0] != "plan":
        return RunView(None, f"No 3-D view of the motion: there is no plan to show ({_no_plan_reason(run)}).")
    data = scene_data(robot, motions, urdf=problem_urdf(run.problem))
    fragment = fragment_html(data, ELEMENT_ID)
    ghosts = [m[0] for m in motions[1:]]
    with_ghosts = (f", with the {' and the '.join(ghosts)} as translucent ghosts" if ghosts
                   else "; no ghost: there is no replay or tracked run to show")
    opt = run.stages.get("optimal")
    optimal = opt is not None and opt.ok and "plan" in opt.trajectories
    doing = ("holding the pose of the plan (the goal is the start: T* = 0)" if optimal and opt.summary.get("hold")
             else f"moving along the {'time-optimal plan' if optimal else 'reference motion'}")
    return RunView(fragment, f"The arm '{robot.name}' ({data['source']}) {doing}{with_ghosts}. "
                             "Play / Pause runs it, the slider scrubs, a link ending in #t=<seconds> "
                             "opens it at that time.")
