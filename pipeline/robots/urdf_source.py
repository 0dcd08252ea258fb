"""Where a URDF comes from (a path, or a robot that example-robot-data ships) and how it is read.

``example-robot-data:ur_description/urdf/ur5_robot.urdf`` names a file inside the installed
example-robot-data distribution (its ``share/example-robot-data/robots`` folder), found through
the package's installed metadata, so a problem file works on any machine that installed it.

:func:`urdf_model` reads the file into a ``pinocchio.Model``. Before Pinocchio sees it, the XML
is checked for what urdfdom reports only as "not a valid URDF model" (two joints or two links of
one name), and ``continuous`` joints are read as revolute joints without position limits (see
:func:`urdf_model` for why).
"""

from __future__ import annotations

import os
import sys
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path
from xml.parsers import expat

import pinocchio as pin

from pipeline.spec.faults import ModelError
from pipeline.spec.text import CONTROL

# the position limits of an unbounded joint: Pinocchio's own "no limit" value, the largest double
UNBOUNDED = repr(sys.float_info.max)

PREFIX = "example-robot-data:"
_SHARE = ("cmeel.prefix/share/example-robot-data/robots", "share/example-robot-data/robots")


def robots_folder() -> Path:
    """example-robot-data's robots folder; ModelError if the package is not installed."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise ModelError("urdf: example-robot-data is not installed (pip install example-robot-data)") from None
    for sub in _SHARE:
        p = Path(str(dist.locate_file(sub)))
        if p.is_dir():
            return p
    raise ModelError("urdf: example-robot-data is installed but its robots folder was not found")


def resolve_urdf(spec: str, base_dir: str | os.PathLike | None = None) -> Path:
    """The URDF file ``spec`` names (see the module docstring); ModelError if there is none."""
    if spec.startswith(PREFIX):
        sub = spec[len(PREFIX):].lstrip("/")
        if ".." in Path(sub).parts:
            raise ModelError(f"urdf: {spec!r} must name a file inside example-robot-data")
        path = robots_folder() / sub
    else:
        path = Path(spec)
        if base_dir is not None and not path.is_absolute():
            path = Path(base_dir) / path
    if path.exists() and not path.is_file():
        what = "a folder" if path.is_dir() else "not a regular file (a device, a pipe or a socket)"
        raise ModelError(f"urdf: {path} exists but is {what}, not a URDF file")
    if not path.is_file():
        raise ModelError(f"urdf: file not found: {path}")
    return path


def _duplicates(root: ET.Element, tag: str) -> list[str]:
    """Names given to more than one ``<tag>`` child of ``<robot>``."""
    seen: dict[str, int] = {}
    for el in root.findall(tag):
        name = el.get("name", "")
        seen[name] = seen.get(name, 0) + 1
    return [n for n, k in seen.items() if k > 1]


def _control_faults(root: ET.Element, path: Path) -> list[str]:
    """The robot, link and joint names that hold a control character (an XML character reference
    such as ``&#13;`` or ``&#x85;`` puts one there): they would reach the reports and the terminal
    raw, so they are refused as a problem file's text is (pipeline.spec.text); repr() shows them."""
    out = []
    for el in [root, *root.findall("link"), *root.findall("joint")]:
        name = el.get("name", "")
        m = CONTROL.search(name)
        if m is not None:
            out.append(f"urdf: {path}: <{el.tag}> name {name!r} contains the control character "
                       f"U+{ord(m.group()):04X}; names may hold no control characters")
    return out


def _xml_tree(text: str) -> ET.Element:
    """The element tree of ``text`` read without namespace processing, as urdfdom reads it (a
    left-over ``xacro:`` prefix without its declaration is a plain tag name); ExpatError if the
    text is not well-formed XML."""
    builder = ET.TreeBuilder()
    parser = expat.ParserCreate()  # no namespace_separator: prefixes stay part of the names
    parser.StartElementHandler = builder.start
    parser.EndElementHandler = builder.end
    parser.CharacterDataHandler = builder.data
    parser.Parse(text, True)
    return builder.close()


def _parse(path: Path) -> ET.Element | None:
    """The ``<robot>`` element of the file, or None if it is not well-formed XML (Pinocchio's
    parser then says what is wrong); ModelError naming the file for what is read but refused."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(f"urdf: {path}: cannot read file ({type(exc).__name__})") from None
    if "<!ENTITY" in text:  # urdfdom expands none either; refused before any parser sees them
        raise ModelError(f"urdf: {path}: XML entity declarations are not supported in a URDF")
    try:
        root = _xml_tree(text)
    except expat.ExpatError:
        return None
    if root.tag != "robot":
        raise ModelError(f"urdf: {path}: the top element must be <robot> (got <{root.tag[:40]}>)")
    return root


def _unbounded_to_revolute(root: ET.Element) -> bool:
    """Rewrite every ``continuous`` joint of ``root`` as ``revolute`` with position limits
    +-UNBOUNDED (its effort and velocity limits kept; urdfdom needs them on a revolute joint:
    0, "not given", where the file has none). True if any joint was rewritten."""
    changed = False
    for joint in root.findall("joint"):
        if joint.get("type") != "continuous":
            continue
        joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit")
        limit.set("effort", limit.get("effort", "0"))
        limit.set("velocity", limit.get("velocity", "0"))
        limit.set("lower", f"-{UNBOUNDED}")
        limit.set("upper", UNBOUNDED)
        changed = True
    return changed


def urdf_model(path: Path) -> pin.Model:
    """The ``pinocchio.Model`` of the URDF file ``path`` (fixed joints merged, no meshes read).

    A URDF ``continuous`` joint is an unbounded revolute joint. Pinocchio models it with two
    configuration coordinates (cos, sin: nq = 2, nv = 1); this pipeline keeps one coordinate per
    joint (the angle, in the problem file, the plan and the reports), so the joint is built as a
    revolute joint about the same axis whose position limits are Pinocchio's "none" (+-the largest
    double). The dynamics are the same: rnea on this model at angle th equals rnea on the
    continuous model at (cos th, sin th). Its effort and velocity limits are the file's.

    Raises ModelError, one line per fault, naming the file: duplicate joint or link names, or
    Pinocchio's own message.
    """
    root = _parse(path)
    faults = [f"urdf: {path}: {tag} name {name!r} is given to more than one <{tag}>"
              for tag in ("joint", "link") for name in (_duplicates(root, tag) if root is not None else ())]
    faults += _control_faults(root, path) if root is not None else []
    if faults:
        raise ModelError("\n".join(faults))
    try:
        if root is not None and _unbounded_to_revolute(root):
            return pin.buildModelFromXML(ET.tostring(root, encoding="unicode"))
        model = pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # pinocchio raises ValueError/RuntimeError with its message
        raise ModelError(f"urdf: {path}: {exc}") from exc
    if root is None:  # not XML to expat (e.g. &#x1b;, which XML 1.0 forbids), yet urdfdom read it
        names = dict.fromkeys([model.name, *(f.name for f in model.frames)])
        faults = [f"urdf: {path}: name {name!r} contains the control character U+{ord(m.group()):04X}; "
                  "names may hold no control characters" for name in names if (m := CONTROL.search(name))]
        if faults:
            raise ModelError("\n".join(faults))
    return model
