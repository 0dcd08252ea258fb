"""From rows to verdicts and statistics: success per sample, and summary.json's figures."""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.spec.schema import SuccessSpec
from pipeline.sweep.sampling import gain_label

STATS = ("mean", "p5", "p50", "p95", "max")


def success_runs(spec, success: SuccessSpec) -> list[str]:
    """The runs the success criteria apply to: the named controllers, else every track
    controller, else the open-loop replay."""
    if success.controllers:
        return list(success.controllers)
    if spec.stages.track is not None:
        return [c.name for c in spec.stages.track.controllers]
    return ["open_loop"]


def judge(row: dict, runs: list[str], success: SuccessSpec) -> tuple[bool, str]:
    """(success, the first criterion missed) of one flat row; a failed simulation never succeeds."""
    if row["status"] != "ok":
        return False, "simulation failed"
    for r in runs:
        for crit in ("final_error_q", "final_error_qd", "peak_torque_ratio"):
            lim = getattr(success, crit)
            v = row.get(f"{r}_{crit}")
            if lim is not None and v is not None and not v <= lim:
                return False, f"{r}_{crit} = {v:.4g} > {lim:g}"
    return True, ""


def key_metric(runs: list[str]) -> list[str]:
    """Columns that rank samples from best to worst: each judged run's final error."""
    return [f"{r}_final_error_q" for r in runs]


def worst_score(row: dict, runs: list[str]) -> float:
    """The larger the worse: +inf for a failed sample, else the max final error of the judged runs."""
    if row["status"] != "ok":
        return float("inf")
    vals = [row[k] for k in key_metric(runs) if row.get(k) is not None]
    return max(vals) if vals else 0.0


def stats(values: np.ndarray) -> dict[str, float | None]:
    """mean, p5, p50, p95, max of finite values (numpy's default linear percentiles); None if empty."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {k: None for k in STATS}
    p5, p50, p95 = np.percentile(v, [5, 50, 95])
    return {"mean": float(np.mean(v)), "p5": float(p5), "p50": float(p50), "p95": float(p95), "max": float(np.max(v))}


def metric_columns(rows: list[dict]) -> list[str]:
    """The scalar metrics summarised: norms and ratios (per-joint columns stay in samples.csv)."""
    cols: list[str] = []
    for r in rows:
        for k in r:
            if (k.endswith("_final_error_q") or k.endswith("_final_error_qd") or k.endswith("_peak_torque_ratio")) \
                    and k not in cols:
                cols.append(k)
    return cols


def summarize(rows: list[dict], points: list[dict], runs: list[str], meta: dict[str, Any]) -> dict[str, Any]:
    """summary.json: counts, success rates (overall, per grid point, per judged run) and per metric
    mean, p5, p50, p95, max over the rows that simulated. No wall times (those go to timing.json)."""
    n = len(rows)
    ok = [r for r in rows if r["status"] == "ok"]
    succ = [r for r in rows if r["success"]]
    per_point = []
    for g, point in enumerate(points):
        sel = [r for r in rows if r["gain_point"] == g]
        per_point.append({"gain_point": g, "gains": point, "label": gain_label(point), "rows": len(sel),
                          "success_rate": (sum(r["success"] for r in sel) / len(sel)) if sel else None})
    metrics = {c: stats(np.array([r.get(c, np.nan) for r in ok], float)) for c in metric_columns(ok)}
    return {**meta, "samples": meta.get("samples", n), "rows": n, "failed": n - len(ok),
            "success_rate": len(succ) / n if n else None, "judged_runs": runs,
            "success_by_gain_point": per_point, "metrics": metrics}
