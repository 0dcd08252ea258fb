"""Numerical settings: configs/default.yaml merged under a problem's ``config:`` overrides."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictInt

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
DEFAULT_CONFIG = CONFIG_DIR / "default.yaml"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class OptimalConfig(_Strict):
    grid: StrictInt = Field(24, ge=4, description="intervals of the direct transcription (structure search)")
    multistart: StrictInt = Field(3, ge=1, le=64, description="initial guesses tried, best refined optimum kept")
    rk_steps: StrictInt = Field(1, ge=1, description="RK4 substeps per direct interval")
    hessian: Literal["limited-memory", "exact"] = "limited-memory"
    ipopt_tol: float = Field(1e-6, gt=0, description="direct NLP tolerance (it only has to find the structure)")
    max_iter: StrictInt = Field(300, ge=1)
    max_wall_time: float = Field(30.0, gt=0, description="s, per IPOPT solve (direct or refinement)")
    refine: StrictBool = True
    refine_margin: float = Field(0.005, ge=0, description="refine structures whose direct T is within this of the best")
    refine_steps: StrictInt = Field(64, ge=4, description="RK6 steps per bang-bang phase in the refinement")
    refine_max_step: float = Field(2.5e-3, gt=0, description="s; longer phases get more RK6 steps")
    goal_tol: float = Field(1e-6, gt=0, description="largest accepted |x(T) - xf| / state scale of the plan")
    refine_tol: float = Field(1e-13, gt=0)
    saturation_tol: float = Field(2e-2, gt=0, lt=0.5, description="|u|/limit above 1 - tol counts as bang")
    max_transition: StrictInt = Field(2, ge=1, description="longest non-bang run (intervals) accepted as one switch")
    fallback_grid: StrictInt = Field(120, ge=8, description="direct grid when the optimum is not bang-bang")
    verify_rtol: float = Field(1e-12, gt=0, le=1e-6, description="rtol of the independent re-integration")
    pmp_check: StrictBool = True
    pmp_grid: StrictInt = Field(1000, ge=10, description="instants of the PMP sign, H and zero-crossing tests")
    baseline_gridpoints: StrictInt = Field(200, ge=10, description="TOPP-RA grid of the baselines")
    workers: Literal["auto"] | Annotated[StrictInt, Field(ge=1)] = Field(
        "auto", description="processes sharing the multi-start solves ('auto': the usable cores)")


class SimulateConfig(_Strict):
    backend: Literal["casadi", "scipy"] = "casadi"
    method: Literal["DOP853", "Radau", "RK45", "LSODA"] = Field("DOP853", description="scipy backend only")
    rtol: float = Field(1e-12, gt=0, le=1e-3)
    atol: float = Field(1e-13, gt=0)
    samples: StrictInt = Field(400, ge=10, description="output samples per run (plots, peaks)")


class ReportConfig(_Strict):
    figures: StrictBool = True
    html: StrictBool = True


class Config(_Strict):
    optimal: OptimalConfig = OptimalConfig()
    simulate: SimulateConfig = SimulateConfig()
    report: ReportConfig = ReportConfig()


def deep_merge(base: dict, over: dict) -> dict:
    """``over`` wins; nested dicts are merged key by key."""
    out = dict(base)
    for k, v in over.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
