"""Numerical settings: configs/default.yaml merged under a problem's ``config:`` overrides.

The models hold the constraints only; every default value lives in configs/default.yaml (the one
source of them), so a key missing from that file is an error, not a silent second default.
Upper bounds keep the work a file can ask for within memory and time on a small machine.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, StrictBool, StrictInt

from pipeline.spec.base import Strict

PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class OptimalConfig(Strict):
    grid: StrictInt = Field(ge=4, le=2000, description="intervals of the direct transcription (structure search)")
    multistart: StrictInt = Field(ge=1, le=64, description="initial guesses tried, best refined optimum kept")
    rk_steps: StrictInt = Field(ge=1, le=16, description="RK4 substeps per direct interval")
    transcription: Literal["auto", "shooting", "collocation"]
    hessian: Literal["limited-memory", "exact"]
    ipopt_tol: PositiveFloat = Field(le=1e-2, description="direct NLP tolerance (it only has to find the structure)")
    max_iter: StrictInt = Field(ge=1, le=10000)
    max_wall_time: PositiveFloat = Field(le=3600, description=(
        "s per solve (direct or refinement): a hang guard only; every answer is bounded by iteration counts, "
        "and a solve that runs past this stops the stage with 'out of wall time', never a coarser answer"))
    refine: StrictBool
    refine_margin: float = Field(ge=0, le=1, description="refine structures whose direct T is within this of the best")
    refine_steps: StrictInt = Field(ge=4, le=4096, description="RK6 steps per bang-bang phase in the refinement")
    refine_max_step: PositiveFloat = Field(description="s; longer phases get more RK6 steps")
    goal_tol: PositiveFloat = Field(le=1e-2, description="largest accepted |x(T) - xf| / state scale of the plan")
    refine_tol: PositiveFloat = Field(le=1e-4)
    saturation_tol: float = Field(gt=0, lt=0.5, description="|u|/limit above 1 - tol counts as bang")
    max_transition: StrictInt = Field(ge=1, le=100, description="longest non-bang run (intervals) accepted as one switch")
    fallback_grid: StrictInt = Field(ge=8, le=4000, description="direct grid when the optimum is not bang-bang")
    verify_rtol: PositiveFloat = Field(le=1e-6, description="rtol of the independent re-integration")
    pmp_check: StrictBool
    pmp_grid: StrictInt = Field(ge=10, le=100000, description="instants of the PMP sign, H and zero-crossing tests")
    pulse_rounds: StrictInt = Field(ge=0, le=20, description="rounds of pulse insertion asked for by the switching functions")
    baseline_gridpoints: StrictInt = Field(ge=10, le=5000, description="TOPP-RA grid of the baselines")
    workers: Literal["auto"] | Annotated[StrictInt, Field(ge=1, le=64)] = Field(
        description="processes sharing the multi-start solves ('auto': the usable cores)")


class SimulateConfig(Strict):
    backend: Literal["casadi", "scipy"]
    method: Literal["DOP853", "Radau", "RK45", "LSODA"] = Field(description="scipy backend only")
    rtol: PositiveFloat = Field(le=1e-3)
    atol: PositiveFloat = Field(le=1e-3)
    samples: StrictInt = Field(ge=10, le=100000, description="output samples per run (plots, peaks)")
    max_wall_time: PositiveFloat = Field(le=3600, description="s per simulation; CVODES checks it between pieces "
                                                             "(within one, its step count bounds it)")
    sampled: Literal["fixed", "adaptive"] = Field(
        description="digital controllers: each sample interval (torque held) by fixed DOP853 "
        "steps <= 1 ms in compiled CasADi calls ('fixed'), or by solve_ivp at rtol/atol ('adaptive')")


class ReportConfig(Strict):
    figures: StrictBool
    html: StrictBool
    plan_rate: PositiveFloat = Field(le=100000, description="Hz, rows of plan.csv (switch instants added)")


class Config(Strict):
    optimal: OptimalConfig
    simulate: SimulateConfig
    report: ReportConfig


def deep_merge(base: dict, over: dict) -> dict:
    """``over`` wins; nested dicts are merged key by key."""
    out = dict(base)
    for k, v in over.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
