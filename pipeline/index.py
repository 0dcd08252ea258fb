"""results/index.{md,html}: one row per problem found under the results folder."""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.report.render import fmt, render_index

# Example 391 surveys control methods; it becomes this table, not a computation.
METHODS = [
    ("Computed torque (feedback linearisation)", "cancel the nonlinear dynamics with the model, impose linear error "
     "dynamics (15.34)-(15.38)", "full nominal model D, H, G", "exact tracking with an exact model; no robustness to "
     "model error by itself"),
    ("Linear (P, PI, PD, PID)", "linearise about an operating point, design a linear controller (15.71)-(15.79)",
     "a local linear model", "stability only near the operating point"),
    ("Adaptive", "estimate uncertain or slowly varying parameters online", "model structure, not values",
     "convergence under persistent excitation; suits low-DOF robots"),
    ("Robust", "design for the nominal model plus bounded uncertainty (e.g. payload range)", "nominal model and "
     "uncertainty bounds", "performance over the whole uncertainty set"),
    ("Gain scheduling", "linear controllers at several operating points, interpolated between them",
     "local linear models along the range", "local, between scheduling points"),
]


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
