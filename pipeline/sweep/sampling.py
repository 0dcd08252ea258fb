"""Drawing the sweep's samples: once, in the parent, before any dispatch.

Every draw comes from one ``numpy.random.Generator(PCG64(seed))``, parameter by parameter in the
order of the file, so a sample's values depend on the seed and the sample count only, never on
the number of workers or the order in which batches finish.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from pipeline.spec.schema import DistributionSpec, SweepSpec


def draw(dist: DistributionSpec, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` values of one distribution, shape (n,)."""
    if dist.uniform is not None:
        return rng.uniform(dist.uniform[0], dist.uniform[1], size=n)
    if dist.normal is not None:
        return rng.normal(dist.normal[0], dist.normal[1], size=n)
    if dist.lognormal is not None:
        return rng.lognormal(dist.lognormal[0], dist.lognormal[1], size=n)
    values = np.asarray(dist.choice, float)
    return values[rng.integers(0, len(values), size=n)]


def draw_samples(spec: SweepSpec, samples: int | None = None, seed: int | None = None) -> tuple[list[str], np.ndarray]:
    """The sampled plant parameters.

    Parameters
    ----------
    spec : SweepSpec
        The problem's ``sweep:`` section.
    samples, seed : int, optional
        Override ``spec.samples`` and ``spec.seed`` (the CLI's --samples, --seed).

    Returns
    -------
    names : list of str
        Parameter names, in the file's order.
    values : ndarray, shape (samples, len(names))
        One row per sample.
    """
    n = spec.samples if samples is None else int(samples)
    rng = np.random.Generator(np.random.PCG64(spec.seed if seed is None else int(seed)))
    names = list(spec.params)
    cols = [draw(spec.params[k], rng, n) for k in names]
    return names, np.column_stack(cols) if cols else np.zeros((n, 0))


def gain_points(spec: SweepSpec) -> list[dict[str, dict[str, float]]]:
    """The grid over controller settings: every combination of the listed values.

    Returns a list of ``{controller: {setting: value}}``; ``[{}]`` when the sweep has no grid.
    """
    axes: list[tuple[str, str, list[float]]] = [(c, g, list(v)) for c, gs in spec.gains.items() for g, v in gs.items()]
    if not axes:
        return [{}]
    out = []
    for combo in itertools.product(*(v for _, _, v in axes)):
        point: dict[str, dict[str, Any]] = {}
        for (c, g, _), val in zip(axes, combo):
            point.setdefault(c, {})[g] = float(val)
        out.append(point)
    return out


def gain_label(point: dict[str, dict[str, float]]) -> str:
    """``'ctc.omega=20'`` style label of a grid point ('nominal' without a grid)."""
    return ", ".join(f"{c}.{g}={v:g}" for c, gs in point.items() for g, v in gs.items()) or "nominal"


def with_gains(spec, point: dict[str, dict[str, float]]):
    """The problem spec with a gain-grid point's controller settings (``{controller: {setting: value}}``)."""
    if not point or spec.stages.track is None:
        return spec
    ctrls = [c.model_copy(update=point.get(c.name, {})) for c in spec.stages.track.controllers]
    track = spec.stages.track.model_copy(update={"controllers": ctrls})
    return spec.model_copy(update={"stages": spec.stages.model_copy(update={"track": track})})
