"""A sample's metrics (the columns of samples.csv) from its runs, the same for every path of the sweep.

Per run (``open_loop`` and each controller): ``<run>_final_error_q`` and ``_final_error_qd``
(max |.| over joints) and per joint ``<run>_final_error_q_<i>`` (i from 1); per controller also
``<run>_peak_torque_<i>`` and ``<run>_peak_torque_ratio`` (max_i peak |Q_i| / limit_i, when the
robot has torque limits).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.sim.tracking import ControllerRun

Row = dict[str, Any]


def _norm(v) -> float:
    return float(np.max(np.abs(np.atleast_1d(np.asarray(v, float)))))


def put_final_errors(metrics: Row, run: str, q, qd, qdes, qddes) -> None:
    """``<run>_final_error_q`` / ``_qd`` (max |.| over joints) and per joint ``..._<i>`` (i from 1)."""
    for k, v in (("final_error_q", q - qdes), ("final_error_qd", qd - qddes)):
        v = np.atleast_1d(np.asarray(v, float))
        metrics[f"{run}_{k}"] = _norm(v)
        for i, x in enumerate(v, 1):
            metrics[f"{run}_{k}_{i}"] = float(x)


def put_controller(metrics: Row, run: ControllerRun, desired: tuple[np.ndarray, np.ndarray], limits) -> None:
    """A controller's metrics from its run: final errors against ``desired = (q_d(T), qd_d(T))``,
    peak torques and, with torque limits (n,), the peak ratio."""
    put_final_errors(metrics, run.name, run.q_final, run.qd_final, *desired)
    peak = np.asarray(run.peak_torque, float)
    for i, x in enumerate(peak, 1):
        metrics[f"{run.name}_peak_torque_{i}"] = float(x)
    if limits is not None:
        metrics[f"{run.name}_peak_torque_ratio"] = float(np.max(peak / limits))
