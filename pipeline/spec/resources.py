"""The shipped configuration and problems, read through importlib.resources.

A wheel carries ``configs/`` and ``problems/`` as the packages ``pipeline.data.configs`` and
``pipeline.data.problems``; in a checkout (an editable install, or ``PYTHONPATH``) they are the
repository's own top-level folders. Either way callers get a ``Traversable`` and never build a
path from ``__file__`` themselves.
"""

from __future__ import annotations

import difflib
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

_CHECKOUT = Path(__file__).resolve().parents[2]


def data_folder(name: str) -> Traversable:
    """``'configs'`` or ``'problems'``: the packaged folder, else the checkout's."""
    try:
        return resources.files(f"pipeline.data.{name}")
    except ModuleNotFoundError:  # a checkout: the folders sit beside the package
        return _CHECKOUT / name


def default_config() -> Traversable:
    """configs/default.yaml: the one source of the numerical defaults."""
    return data_folder("configs") / "default.yaml"


def shipped_problems() -> dict[str, Traversable]:
    """Problem name (file stem) -> its file, sorted by name."""
    folder = data_folder("problems")
    files = [f for f in folder.iterdir() if f.name.endswith(".yaml")]
    return {f.name[: -len(".yaml")]: f for f in sorted(files, key=lambda f: f.name)}


def shipped_problem(name: str) -> Traversable:
    """The shipped problem ``name``; KeyError with a did-you-mean when there is none."""
    found = shipped_problems()
    if name in found:
        return found[name]
    hint = difflib.get_close_matches(name, list(found), n=1)
    raise KeyError(f"no shipped problem named {name!r}" + (f"; did you mean '{hint[0]}'?" if hint else
                                                           " (`pipeline list` shows them)"))
