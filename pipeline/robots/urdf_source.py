"""Where a URDF comes from: a path, or a robot that example-robot-data ships.

``example-robot-data:ur_description/urdf/ur5_robot.urdf`` names a file inside the installed
example-robot-data distribution (its ``share/example-robot-data/robots`` folder), found through
the package's installed metadata, so a problem file works on any machine that installed it.
"""

from __future__ import annotations

import os
from importlib import metadata
from pathlib import Path

from pipeline.spec.faults import ModelError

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
    if not path.is_file():
        raise ModelError(f"urdf: file not found: {path}")
    return path
