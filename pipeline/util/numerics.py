"""Small numerical helpers shared by several modules."""

from __future__ import annotations

from typing import Callable

import numpy as np


def zoom_argmax(f: Callable[[np.ndarray], np.ndarray], lo: float, hi: float, *, samples: int = 401,
                zooms: int = 3) -> tuple[float, float]:
    """Maximise a smooth scalar function on [lo, hi] by a vectorised scan and ``zooms`` rescans
    of the cell around the best point (each ``samples/2`` times finer): ``(x*, f(x*))``.

    ``f`` maps an array of abscissae to an array of values. Without derivatives or an import of
    scipy.optimize, three zooms of 401 points resolve the maximiser to ~1e-10 of the interval.
    """
    best_x, best_f = lo, -np.inf
    for _ in range(zooms + 1):
        x = np.linspace(lo, hi, samples)
        y = np.asarray(f(x), float)
        k = int(np.argmax(y))
        if y[k] > best_f:
            best_x, best_f = float(x[k]), float(y[k])
        h = x[1] - x[0]
        lo, hi = max(x[k] - h, lo), min(x[k] + h, hi)
    return best_x, best_f
