"""The exception tree: every failure the pipeline raises on purpose derives from PipelineError.

Subclasses also derive from the matching built-in (ValueError, RuntimeError) so that callers who
do not know this package can still catch them sensibly.
"""

from __future__ import annotations

import difflib
import re
from typing import Any, Callable, Sequence

from pydantic import ValidationError


class PipelineError(Exception):
    """Root of every deliberate pipeline failure."""


class InputError(PipelineError, ValueError):
    """A problem or config file is invalid. Carries every fault found, not only the first.

    Parameters
    ----------
    path : str
        The file the faults belong to.
    faults : list of (key, message)
        ``key`` is a dotted key path such as ``robot.torque_limits[1]``.
    """

    def __init__(self, path: str, faults: list[tuple[str, str]]):
        self.path = str(path)
        self.faults = list(faults)
        super().__init__("\n".join(self.lines()))

    def lines(self) -> list[str]:
        return [f"{self.path}: {key}: {msg}" if key else f"{self.path}: {msg}"
                for key, msg in self.faults]


class InfeasibleError(InputError):
    """The task cannot be done within the limits (diagnosed before any solve)."""


class ModelError(PipelineError, ValueError):
    """A robot model cannot be built from its description."""


class SolverError(PipelineError, RuntimeError):
    """A numerical solver failed; stages turn this into a failed StageResult."""


# ---- the one fault formatter ------------------------------------------------------------------------
_INTERNAL = ("float", "int", "str", "bool", "list[...]", "constrained-float", "dict[str,...]")


def key_of(loc: Sequence[Any]) -> str:
    """('robot', 'torque_limits', 1) -> 'robot.torque_limits[1]'."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else ("." if out else "") + str(part)
    return out


def clean_loc(loc: Sequence[Any]) -> tuple:
    """Drop pydantic's internal location parts (validator and type names of union branches)."""
    return tuple(p for p in loc if not (isinstance(p, str) and (
        p.startswith("function-") or p in _INTERNAL or ("[" in p and p.endswith("]") and not p.startswith("[")))))


def validation_faults(err: ValidationError, fields_at: Callable[[tuple], list[str]],
                      locate: Callable[[tuple], tuple] = clean_loc, prefix: str = "") -> list[tuple[str, str]]:
    """Every fault of a pydantic ValidationError as (dotted key, one-line message).

    ``fields_at(loc)`` names the keys allowed where pydantic's location ``loc`` points (for "did
    you mean"); ``locate`` turns that location into the user's key path. One message per key: a union field
    fails in each of its branches, and the first one says enough.
    """
    from pipeline.spec.base import short

    out: dict[str, str] = {}
    for e in err.errors():
        raw = clean_loc(tuple(e["loc"]))
        loc = locate(raw)
        key = key_of(((prefix,) if prefix else ()) + loc)
        typ, ctx, got = e["type"], e.get("ctx", {}) or {}, short(e.get("input"))
        if typ in ("union_tag_invalid", "union_tag_not_found"):  # a discriminated union: the 'kind' key
            key += "." + str(ctx.get("discriminator", "kind")).strip("'")
            tags = [t.strip(" '") for t in str(ctx.get("expected_tags", "")).split(",") if t.strip()]
            if typ == "union_tag_not_found":
                msg = "required key is missing" + (f" (one of: {', '.join(tags)})" if tags else "")
            else:
                hint = difflib.get_close_matches(str(ctx.get("tag")), tags, n=1)
                msg = f"unknown kind {short(ctx.get('tag'))}" + (f", did you mean '{hint[0]}'?" if hint else
                                                                  f" (known: {', '.join(tags)})")
        elif typ == "extra_forbidden":
            allowed = fields_at(raw[:-1])
            hint = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
            msg = "unknown key" + (f", did you mean '{hint[0]}'?" if hint else
                                   f" (allowed: {', '.join(allowed)})" if allowed else "")
        elif typ == "missing":
            msg = "required key is missing"
        elif typ in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
            op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[typ]
            bound = next(v for k, v in ctx.items() if k in ("gt", "ge", "lt", "le"))
            msg = f"must be {op} {bound:g} (got {got})" if isinstance(bound, (int, float)) else \
                f"must be {op} {bound} (got {got})"
        elif typ == "finite_number":
            msg = f"must be finite (got {got})"
        elif typ == "value_error":
            text = str(ctx.get("error", e["msg"]))
            msg = text if isinstance(e.get("input"), dict) or not loc else f"{text} (got {got})"
            one = re.fullmatch(r"params\.(\w+):? (.*)", msg, re.S)
            if one and key.endswith("params"):  # a parameter-map validator names the parameter: key it
                key, msg = f"{key}.{one.group(1)}", one.group(2)
        else:
            msg = f"{e['msg'][0].lower()}{e['msg'][1:]} (got {got})"
        out.setdefault(key, msg)
    return list(out.items())
