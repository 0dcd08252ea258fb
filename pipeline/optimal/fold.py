"""A multi-start guess for a joint turned far: the other joints fold the arm while it turns.

A joint that turns by more than half a turn spends most of the motion spinning, at a speed its
inertia D_ii decides, and D_ii depends on the other joints. The fastest motion then folds the arm
(the others move to where D_ii is least), spins, and unfolds: a 2R shoulder turned 2.2 times
(seed-0 corpus task planar_2r-036) takes 1.890 s with the elbow folded to pi (rockit N = 100 and
200 agree to 2e-4 s), while every start of the straight-line family stopped in basins of
2.27-2.54 s. The guess: the turning joint on its straight line with a bang-bang torque, every other
revolute joint eased from its start to the folded pose over the first quarter, held there, and
eased to its goal over the last quarter (prismatic joints stay on their line: folding is what a
revolute joint can do without a limit).
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.optimize import minimize

FOLD_TRAVEL = np.pi  # the turning joint must travel more than this (rad): spinning dominates the motion
FOLD_RATIO = 0.75    # and folding must bring its inertia below this fraction of its value on the line
RAMP = 0.25          # the share of the motion over which the others fold (and, at the end, unfold)
SEEDS = 5            # Nelder-Mead starts per folding joint, evenly over a turn (5^2 for a 3-joint arm)


def folded_pose(robot, q: np.ndarray, i: int, joints: list[int]) -> tuple[np.ndarray, float]:
    """(values of ``joints``, D_ii there): the least inertia of joint i over ``joints`` (revolute),
    the others at ``q``, each value the representative nearest its value in ``q``."""
    def inertia(z):
        x = q.copy()
        x[joints] = z
        return float(robot.D(x)[i, i])

    grid = np.linspace(-np.pi, np.pi, SEEDS, endpoint=False)
    best = min((minimize(inertia, np.array(z0), method="Nelder-Mead",
                         options={"xatol": 1e-6, "fatol": 1e-12, "maxiter": 400})
                for z0 in itertools.product(grid, repeat=len(joints))), key=lambda r: (r.fun, tuple(r.x)))
    z = q[joints] + ((best.x - q[joints] + np.pi) % (2 * np.pi) - np.pi)
    return z, inertia(z)


def fold_guess(robot, x0, xf, limits, N: int) -> tuple[str, float, np.ndarray, np.ndarray] | None:
    """``(label, T0, X, U)`` on N intervals (module docstring), or None where folding cannot
    pay: no revolute joint turns by more than FOLD_TRAVEL, no other revolute joint can fold, or
    folding leaves the turning joint's inertia above FOLD_RATIO of its value halfway along the line.

    T0 = 1.3 x the longer of the folded spin (a double integrator of inertia D_ii at the fold,
    full torque: 2 sqrt(travel D_ii / Qmax_i)) and the folding there and back (each folding joint
    likewise, D_jj at the fold), as the multi-start's other guesses take 1.3 x their estimate.
    Gravity is left out: :func:`pipeline.optimal.direct.time_estimate` derates every torque by the
    largest holding torque, which over a turn averages out (it put T0 at 11 s on planar_2r-036,
    whose optimum takes 1.89 s)."""
    n = robot.nq
    x0, xf, limits = (np.asarray(v, float) for v in (x0, xf, limits))
    q0, qf = x0[:n], xf[:n]
    revolute = [k for k in range(n) if robot.JOINTS[k] == "revolute"]
    travel = np.abs(qf - q0)
    if not revolute:
        return None
    i = max(revolute, key=lambda k: (travel[k], -k))
    others = [k for k in revolute if k != i]
    if travel[i] <= FOLD_TRAVEL or not others:
        return None
    mid = 0.5 * (q0 + qf)
    z, D_fold = folded_pose(robot, mid, i, others)
    if D_fold > FOLD_RATIO * float(robot.D(mid)[i, i]):
        return None
    fold = mid.copy()
    fold[others] = z
    D = np.diag(robot.D(fold))[others]

    def reach(a, b):  # the slowest folding joint from a to b, a double integrator at full torque
        return float(np.max(2.0 * np.sqrt(np.abs(b - a) * D / limits[others])))

    T_spin = 2.0 * np.sqrt(travel[i] * D_fold / limits[i])
    T0 = 1.3 * max(T_spin, reach(q0[others], z) + reach(z, qf[others]))

    s = np.linspace(0.0, 1.0, N + 1)
    q = q0[None, :] + s[:, None] * (qf - q0)[None, :]
    qd = np.tile((qf - q0) / T0, (N + 1, 1))
    r = np.clip(np.minimum(s, 1.0 - s) / RAMP, 0.0, 1.0)  # 0 at the ends, 1 on the middle half
    w = 0.5 - 0.5 * np.cos(np.pi * r)
    dw = np.where((r > 0) & (r < 1), 0.5 * np.pi * np.sin(np.pi * r) / RAMP * np.sign(0.5 - s), 0.0) / T0
    line = q[:, others]
    q[:, others] = line * (1 - w[:, None]) + z[None, :] * w[:, None]
    qd[:, others] = qd[:, others] * (1 - w[:, None]) + (z[None, :] - line) * dw[:, None]
    qd[0], qd[-1] = x0[n:], xf[n:]
    tm = (np.arange(N) + 0.5) / N
    U = np.clip(np.array([robot.G(q[k]) for k in range(N)]), -limits, limits)
    U[:, i] = np.where(tm < 0.5, 1.0, -1.0) * np.sign(qf[i] - q0[i]) * limits[i]
    return f"fold for {robot.joint_names[i]} (exact Hessian)", T0, np.hstack([q, qd]), U
