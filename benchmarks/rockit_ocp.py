"""The "naive direct method" baseline: the same OCP written once in rockit, solved once.

    min T  s.t.  x' = f(x, u) (15.33),  x(0) = x0,  x(T) = xf,  -Qmax <= u <= Qmax

Transcription: ``FreeTime``, ``MultipleShooting(N, M=2, intg='rk')`` (rockit's RK4, 2 steps
per control interval, piecewise-constant u), IPOPT with rockit's defaults (exact Hessian, tol
1e-8); only IPOPT's printing is switched off. The dynamics are the pipeline robot's own CasADi
function ``robot.fn.ode(x, u)`` called on rockit's MX symbols, so both methods solve the same
model.

Initial guess (documented, and the same for every problem): T0 = 1.3 x the pipeline's rough time
estimate ``pipeline.optimal.direct.time_estimate`` (the T0 of the pipeline's own multi-start), states
linearly interpolated from x0 to xf over the N+1 shooting nodes, controls zero (rockit's
default). No multi-start, no structure detection, no refinement: T comes straight off the grid,
so its error shrinks only like a power of 1/N (first order when a switch falls between grid
points).

rockit is a benchmark-only dependency (``pip install rockit-meco``, the ``bench`` extra); the
pipeline never imports it.

Run as a script to time a whole process (imports + problem loading + one solve)::

    python benchmarks/rockit_ocp.py problems/exercise_08.yaml --N 100
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def solve(robot, x0, xf, limits, *, N: int, M: int = 2, T0: float | None = None,
          ipopt_options: dict | None = None, velocity_limits=None, position_limits=None) -> dict:
    """Build and solve the rockit OCP. Returns a dict with T, wall times and IPOPT stats.

    ``wall_time_s`` covers everything from ``Ocp(...)`` to ``sol.value(ocp.T)``: problem
    construction, transcription and the IPOPT solve (rockit's import is excluded; it is timed
    by the caller once). ``peak_speed_ratio`` (with ``velocity_limits``): the largest |qd_i| / v_i on
    rockit's integrator grid refined 8 x, where the limit, imposed at the nodes only, may be exceeded;
    ``position_limits`` (n, 2): lower <= q_i <= upper at the nodes.
    """
    from rockit import FreeTime, MultipleShooting, Ocp

    from pipeline.optimal.direct import time_estimate

    x0, xf, limits = (np.asarray(v, float) for v in (x0, xf, limits))
    n = robot.nq
    if T0 is None:
        T0 = 1.3 * time_estimate(robot, x0, xf, limits)
    tic = time.perf_counter()
    ocp = Ocp(T=FreeTime(T0))
    x = ocp.state(2 * n)
    u = ocp.control(n)
    ocp.set_der(x, robot.fn.ode(x, u))
    ocp.subject_to(-limits <= (u <= limits))
    if velocity_limits is not None:  # |qd_i| <= v_i on rockit's grid, as our direct OCP bounds its nodes
        v = np.asarray(velocity_limits, float)
        ocp.subject_to(-v <= (x[n:] <= v))
    if position_limits is not None:  # lower <= q_i <= upper on rockit's grid, (n, 2)
        pl = np.asarray(position_limits, float)
        ocp.subject_to(pl[:, 0] <= (x[:n] <= pl[:, 1]))
    ocp.subject_to(ocp.at_t0(x) == x0)
    ocp.subject_to(ocp.at_tf(x) == xf)
    ocp.add_objective(ocp.T)
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"}
    opts.update(ipopt_options or {})
    ocp.solver("ipopt", opts)
    ocp.method(MultipleShooting(N=N, M=M, intg="rk"))
    s = np.linspace(0.0, 1.0, N + 1)
    ocp.set_initial(x, x0[:, None] * (1 - s)[None, :] + xf[:, None] * s[None, :])
    t_setup = time.perf_counter() - tic
    peak_speed = None
    try:
        sol = ocp.solve()
        T = float(sol.value(ocp.T))
        stats = sol.stats
        status, ok = str(stats.get("return_status")), bool(stats.get("success"))
        _, U = sol.sample(u, grid="control")
        if velocity_limits is not None:  # imposed at the nodes only: measure it between them
            _, Xr = sol.sample(x, grid="integrator", refine=8)
            peak_speed = float(np.max(np.abs(np.asarray(Xr)[:, n:]) / np.asarray(velocity_limits, float)[None, :]))
    except RuntimeError as exc:  # IPOPT failure: rockit raises, the partial iterate is still there
        stats, status, ok, U = {}, f"error: {str(exc).splitlines()[-1][:80]}", False, None
        try:
            nc = ocp.non_converged_solution
            T = float(nc.value(ocp.T))
            stats = dict(nc.stats)  # IPOPT's return status and iteration count of the failed solve
            status = f"error: {stats.get('return_status', status)}"
        except Exception:  # noqa: BLE001
            T = float("nan")
    wall = time.perf_counter() - tic
    return {"T": T, "wall_time_s": wall, "setup_s": t_setup, "status": status, "success": ok,
            "iterations": int(stats.get("iter_count", -1)), "N": N, "M": M, "T0": float(T0),
            "U": None if U is None else np.asarray(U).reshape(-1, n),
            "peak_speed_ratio": peak_speed}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("problem")
    p.add_argument("--N", type=int, default=100)
    p.add_argument("--M", type=int, default=2)
    a = p.parse_args(argv)
    tic = time.perf_counter()
    from pipeline.loading import load_problem

    prob = load_problem(a.problem)
    vel = prob.velocity_limits if prob.spec.stages.optimal.state_limits else None  # as our stage plans
    r = solve(prob.robot, prob.x0, prob.xf, prob.limits, N=a.N, M=a.M, velocity_limits=vel)
    r.pop("U")
    r["process_wall_s_after_start"] = time.perf_counter() - tic
    print(json.dumps(r))
    return 0 if r["success"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
