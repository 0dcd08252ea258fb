"""results/index.{md,html}: one row per problem found under the results folder."""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.chapter.survey import METHODS  # Example 391's table
from pipeline.report.render import fmt, render_index


def _key_answers(ans: dict, limit: int = 4) -> list[str]:
    items = [f"{k} = {fmt(v, 6)}" for k, v in list(ans.items())[:limit]]
    if len(ans) > limit:
        items.append(f"... {len(ans) - limit} more in the report")
    return items


def update_index(out_dir: str | Path) -> None:
    out = Path(out_dir)
    rows = []
    for s in sorted(out.glob("*/summary.json")):
        if s.parent.name.startswith("."):
            continue
        d = json.loads(s.read_text())
        rows.append({"id": d["problem"], "title": d["title"], "status": d.get("status", "ok"),
                     "key_answers": _key_answers(d.get("answers", {})), "source": d.get("source", ""),
                     "group": "Examples" if d["problem"].startswith("example") else "Exercises",
                     "misprints": len(d.get("misprints", []))})
    render_index(rows, out, {"methods": METHODS})
