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
    ("pipeline.optimal.pmp", "verify_bang_bang", "PMP check"),
    ("pipeline.stages.optimal", "verify_bang_bang", "PMP check"),
    ("pipeline.stages.optimal", "run_law", "plan integration"),
    ("pipeline.stages.optimal", "simulate", "plan integration"),
    ("pipeline.stages.optimal", "cubic_min_time", "cubic baseline"),
    ("pipeline.stages.optimal", "_cubic_trajectory", "cubic baseline"),
)
PART_ORDER = ("build NLP", "direct solves", "detect", "refine (RK6 shooting)", "PMP check",
              "plan integration", "cubic baseline")


@contextlib.contextmanager
def breakdown(log=None):
    """Wrap the stage's building blocks with timers; yields a dict label -> seconds.

    ``DirectOCP`` is wrapped (as a subclass) so that its construction counts as "build NLP" and
    every ``solve`` call as "direct solves". Nested wrapped calls (none today) would be counted
    twice. ``log(line)``, if given, receives ``start<TAB>label<TAB>t`` and
    ``end<TAB>label<TAB>seconds<TAB>info`` for every call (t = time.time()) (``info``: IPOPT iterations and status
    of the result, when it has them), so that a caller that has to stop a runaway process still
    knows where its time went.
    """
    acc: dict = defaultdict(float)
    saved = []

    def note(event, label, value, result=None):
        if log is None:
            return
        info = ""
        if result is not None:
            it, st = getattr(result, "iterations", None), getattr(result, "status", None)
            info = f"{it} it, {st}" if it is not None else ""
        log(f"{event}\t{label}\t{value:.6f}\t{info}")

    def timed_call(part, fn, /, *a, **k):  # positional-only: the wrapped call may take 'label='
        t0 = time.perf_counter()
        note("start", part, time.time())  # absolute: the reader may be another process
        out = None
        try:
            out = fn(*a, **k)
            return out
        finally:
            dt = time.perf_counter() - t0
            acc[part] += dt
            note("end", part, dt, out)

    def wrap(fn, label):
        def inner(*a, **k):
            return timed_call(label, fn, *a, **k)
        return inner

    def wrap_ocp(cls):
        # a subclass, not a factory: class attributes (static helpers) stay reachable
        class TimedOCP(cls):
            def __init__(self, *a, **k):
                timed_call("build NLP", super().__init__, *a, **k)

            def solve(self, *a, **k):
                return timed_call("direct solves", super().solve, *a, **k)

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


def parse_log(text: str, now: float) -> dict:
    """Parts (label -> s) from a breakdown log; a part still running at ``now`` (time.time()) is
    counted up to then and reported in ``running``. Also the per-call list."""
    parts: dict = defaultdict(float)
    calls, open_ = [], {}
    for line in text.splitlines():
        f = line.split("\t")
        if len(f) < 3 or f[0] not in ("start", "end"):
            continue
        if f[0] == "start":
            open_[f[1]] = float(f[2])
        else:
            parts[f[1]] += float(f[2])
            open_.pop(f[1], None)
            calls.append((f[1], float(f[2]), f[3] if len(f) > 3 else ""))
    running = {k: max(now - t0, 0.0) for k, t0 in open_.items()}
    for k, v in running.items():
        parts[k] += v
    return {"parts": dict(parts), "running": running, "calls": calls}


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
