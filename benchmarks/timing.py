"""Timing helpers of the benchmark: wall and CPU time, repeats, per-part breakdown of the
optimal stage, machine description.

Wall time is ``time.perf_counter``; CPU time is ``time.process_time`` (this process) or the
children's user+sys from ``resource.getrusage`` (subprocesses). On a machine shared with other
jobs the wall time grows with the load while the CPU time of a single-threaded solver barely
moves, so both are recorded; the load average before and after the run is in the report.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field
from importlib import metadata


@dataclass
class Timing:
    """Repeated measurements of one thing: ``wall`` and ``cpu`` lists in seconds."""

    wall: list = field(default_factory=list)
    cpu: list = field(default_factory=list)

    @property
    def median(self) -> float:
        return statistics.median(self.wall) if self.wall else float("nan")

    @property
    def cpu_median(self) -> float:
        return statistics.median(self.cpu) if self.cpu else float("nan")

    @property
    def best(self) -> float:
        return min(self.wall) if self.wall else float("nan")

    @property
    def n(self) -> int:
        return len(self.wall)


def timed(fn, repeat: int = 1):
    """Call ``fn()`` ``repeat`` times; return (last result, Timing)."""
    t = Timing()
    out = None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        t.wall.append(time.perf_counter() - w0)
        t.cpu.append(time.process_time() - c0)
    return out, t


def timed_subprocess(cmd: list[str], repeat: int = 1, cwd=None, env=None):
    """Run ``cmd`` ``repeat`` times; Timing of the whole process (wall, children's CPU) and the
    last CompletedProcess."""
    t = Timing()
    proc = None
    for _ in range(repeat):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        w0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
        t.wall.append(time.perf_counter() - w0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t.cpu.append((r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime))
    return proc, t


# ---- breakdown of the optimal stage ----------------------------------------------------------------
# (module, attribute, label): callables looked up by pipeline.stages.optimal at call time. Only
# those that exist are wrapped, so the breakdown survives refactors of the stage (a part that
# moved elsewhere simply lands in "other").
PARTS = (
    ("pipeline.stages.optimal", "DirectOCP", "build NLP"),
    ("pipeline.stages.optimal", "detect", "detect"),
    ("pipeline.stages.optimal", "refine", "refine (RK6 shooting)"),
    ("pipeline.pmp", "verify_bang_bang", "PMP check"),
    ("pipeline.stages.optimal", "verify_bang_bang", "PMP check"),
    ("pipeline.stages.optimal", "run_law", "plan integration"),
    ("pipeline.stages.optimal", "simulate", "plan integration"),
    ("pipeline.stages.optimal", "cubic_min_time", "cubic baseline"),
    ("pipeline.stages.optimal", "_cubic_trajectory", "cubic baseline"),
    ("pipeline.baselines", "run_baselines", "toppra/ruckig"),
)
PART_ORDER = ("build NLP", "direct solves", "detect", "refine (RK6 shooting)", "PMP check",
              "plan integration", "cubic baseline", "toppra/ruckig")


@contextlib.contextmanager
def breakdown():
    """Wrap the stage's building blocks with timers; yields a dict label -> seconds.

    ``DirectOCP`` is wrapped so that its construction counts as "build NLP" and every
    ``solve`` call as "direct solves". Nested wrapped calls (none today) would be counted twice.
    """
    acc: dict = defaultdict(float)
    saved = []

    def wrap(fn, label):
        def inner(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                acc[label] += time.perf_counter() - t0
        return inner

    def wrap_ocp(cls):
        # a subclass, not a factory: class attributes (static helpers) stay reachable
        class TimedOCP(cls):
            def __init__(self, *a, **k):
                t0 = time.perf_counter()
                try:
                    super().__init__(*a, **k)
                finally:
                    acc["build NLP"] += time.perf_counter() - t0

            def solve(self, *a, **k):
                t0 = time.perf_counter()
                try:
                    return super().solve(*a, **k)
                finally:
                    acc["direct solves"] += time.perf_counter() - t0

        TimedOCP.__name__ = TimedOCP.__qualname__ = cls.__name__
        return TimedOCP

    try:
        for mod_name, attr, label in PARTS:
            mod = importlib.import_module(mod_name)
            if not hasattr(mod, attr):
                continue
            orig = getattr(mod, attr)
            saved.append((mod, attr, orig))
            setattr(mod, attr, wrap_ocp(orig) if attr == "DirectOCP" else wrap(orig, label))
        yield acc
    finally:
        for mod, attr, orig in reversed(saved):
            setattr(mod, attr, orig)


# ---- machine ----------------------------------------------------------------------------------------
PACKAGES = ("casadi", "pin", "toppra", "ruckig", "rockit-meco", "osqp", "numpy", "scipy", "pydantic",
            "matplotlib")


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def nproc() -> str:
    try:
        return subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return str(os.cpu_count())


def git_state(root) -> str:
    """Commit and whether the tree differs from it (read-only git calls, no index refresh)."""
    env = dict(os.environ, GIT_OPTIONAL_LOCKS="0")
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, env=env,
                              capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "--no-optional-locks", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, env=env, capture_output=True, text=True).stdout.strip()
        return f"{head}" + (f" + uncommitted changes in {len(dirty.splitlines())} tracked file(s)" if dirty else "")
    except OSError:
        return "unknown"


def machine(root) -> dict:
    out = {"nproc": nproc(), "cpu": cpu_model(), "python": platform.python_version(),
           "platform": platform.platform(), "git": git_state(root)}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "not installed"
    try:
        out["memory"] = f"{os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES') / 2**30:.1f} GiB"
    except (ValueError, OSError):
        pass
    return out


def loadavg() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def say(*a):
    print(*a, flush=True, file=sys.stdout)
