"""Text that a problem file gives (titles, notes, names, units): no control characters.

A YAML escape such as ``"\\x1b[2J"`` or ``"\\a"`` puts raw control bytes into a string; HTML
escaping leaves them as they are, so they would reach report.html, report.md and a terminal.
They are refused at load time, like any other fault of the file, with the key that holds them:
C0 controls other than tab and newline (carriage return included), DEL, and the C1 controls
U+0080-U+009F. Nothing is replaced silently: the file says what the report shows.
"""

from __future__ import annotations

import re
from typing import Any

from pipeline.spec.faults import key_of

CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")
MAX_FAULTS = 20  # a file full of them needs no thousand lines to say so


def _fault(text: str) -> str | None:
    m = CONTROL.search(text)
    if m is None:
        return None
    return (f"contains the control character U+{ord(m.group()):04X} at character {m.start() + 1}; "
            "text may hold tabs and line breaks but no other control characters")


def control_character_faults(data: Any) -> list[tuple[str, str]]:
    """(dotted key, message) for every string of ``data`` (a parsed YAML document: dicts, lists,
    scalars), keys included, that holds a control character (see the module docstring).

    At most ``MAX_FAULTS`` faults, the last of them saying how many more there are.
    """
    out: list[tuple[str, str]] = []
    stack: list[tuple[tuple, Any]] = [((), data)]
    while stack:
        loc, value = stack.pop()
        if isinstance(value, str):
            msg = _fault(value)
            if msg:
                out.append((key_of(loc), msg))
        elif isinstance(value, dict):
            for k, v in reversed(list(value.items())):
                msg = _fault(k) if isinstance(k, str) else None
                if msg:
                    out.append((key_of(loc), f"a key {msg} (got {k!r:.60})"))
                    continue
                stack.append((loc + (k,), v))
        elif isinstance(value, (list, tuple)):
            stack.extend((loc + (i,), v) for i, v in reversed(list(enumerate(value))))
    if len(out) > MAX_FAULTS:
        out = out[: MAX_FAULTS - 1] + [("", f"... and {len(out) - MAX_FAULTS + 1} more strings with control "
                                            "characters")]
    return out
