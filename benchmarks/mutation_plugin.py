"""pytest plugin of benchmarks/mutation.py; loaded with ``-p mutation_plugin`` in two modes.

``MUTATION_MODE=coverage``: run the tests once and record, per line of the mutated modules,
which tests execute it (coverage.py dynamic contexts). Results cached by ``functools.lru_cache``
(a shipped problem run once per session, a compiled integrator) are computed by the first test
that asks and only looked up by the others; so every lru_cache of the package and the tests is
replaced by one that records who computed and who used each entry, and a line run while an
entry was computed counts as covered by every test that used it. The pipeline's own forking is
switched off (``os.fork`` removed) so that no covered line runs in a child coverage cannot see.
The package's plain-dict caches (``_DICT_CACHES``) are emptied before every test for the same reason.

``MUTATION_MODE=mutate``: collect the tests once (the unmutated package imported), then for each
planned mutant fork a child that swaps the mutated function's code object in (or re-executes a
mutated module-level assignment or default value, mutants.py) and runs that mutant's tests with
``runtestprotocol``, stopping at the first failure. Two children run at once
(``MUTATION_JOBS``). Mutants that cannot be applied so (class bodies, decorators, code run at
import) run in a fresh ``pytest`` process on a copy of the repository holding the mutated file.
"""

from __future__ import annotations

import ast
import copy
import functools
import gc
import importlib
import json
import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest

MODE = os.environ.get("MUTATION_MODE", "")
ROOT = Path(__file__).resolve().parent.parent

# ---- coverage mode -----------------------------------------------------------------------------
if MODE == "coverage":
    import coverage

    _files = json.loads(os.environ["MUTATION_FILES"])
    _cov = coverage.Coverage(data_file=None, config_file=False, include=[str(ROOT / f) for f in _files])
    _stack = [""]                       # current context: "" (import, collection), a test, "cache:N"
    _uses: dict[str, set[str]] = {}     # context -> cache entries it used (computed or looked up)
    _incl: dict[str, float] = {}        # cache entry -> wall time of its computation
    _children: dict[str, float] = {}    # context -> wall time of the entries computed directly in it
    _durations: dict[str, float] = {}
    _failed: set[str] = set()
    _orig_lru = functools.lru_cache
    _RUN = os.environ.get("MUTATION_RUN", "r0")

    def _enter(ctx: str) -> None:
        _stack.append(ctx)
        _cov.switch_context(ctx)

    def _leave() -> None:
        _stack.pop()
        _cov.switch_context(_stack[-1])

    def _tracking_lru_cache(maxsize=128, typed=False):
        if callable(maxsize):            # @lru_cache without arguments
            return _tracking_lru_cache()(maxsize)

        def deco(fn):
            if not getattr(fn, "__module__", "").startswith(("pipeline", "tests", "conftest")):
                return _orig_lru(maxsize, typed)(fn)
            store: dict = {}

            @functools.wraps(fn)
            def wrapper(*args, **kwargs):
                key = functools._make_key(args, kwargs, typed)
                if key not in store:
                    eid = f"cache:{_RUN}:{len(_incl)}:{fn.__qualname__}"  # unique across merged runs
                    _incl[eid] = 0.0
                    parent = _stack[-1]
                    _uses.setdefault(parent, set()).add(eid)
                    t0 = time.perf_counter()
                    _enter(eid)
                    try:
                        value = fn(*args, **kwargs)
                    finally:
                        _leave()
                        dt = time.perf_counter() - t0
                        _incl[eid] = dt
                        _children[parent] = _children.get(parent, 0.0) + dt
                    store[key] = (eid, value)
                    return value
                eid, value = store[key]
                _uses.setdefault(_stack[-1], set()).add(eid)
                return value

            wrapper.cache_clear = store.clear               # type: ignore[attr-defined]
            wrapper.cache_info = lambda: len(store)         # type: ignore[attr-defined]
            return wrapper
        return deco

    functools.lru_cache = _tracking_lru_cache  # type: ignore[assignment]
    if hasattr(os, "fork"):
        del os.fork                     # pipeline.util.parallel then computes everything in process
    _cov.start()

    # the package's caches that are plain dicts, not lru_cache (per model class or robot): emptied
    # before every test, so that each test that needs an entry runs (and is credited with) its lines
    _DICT_CACHES = (("pipeline.robots.robot", "_PARAMETRIC"), ("pipeline.optimal.arcs", "_MIXED"),
                    ("pipeline.optimal.bangbang", "_PHASE_MAPS"), ("pipeline.optimal.bangbang", "_SENS_MAPS"),
                    ("pipeline.optimal.pmp", "_FUNCTIONS"))

    def _clear_dict_caches() -> None:
        import importlib

        for mod, name in _DICT_CACHES:
            getattr(importlib.import_module(mod), name).clear()

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item, nextitem):
        _clear_dict_caches()
        t0 = time.perf_counter()
        _enter(item.nodeid)
        try:
            yield
        finally:
            _leave()
            _durations[item.nodeid] = time.perf_counter() - t0

    def pytest_runtest_logreport(report):
        if report.failed:
            _failed.add(report.nodeid)

    def pytest_sessionfinish(session):
        _cov.stop()
        data = _cov.get_data()
        lines: dict[str, dict[int, list[str]]] = {}
        for f in data.measured_files():
            rel = str(Path(f).resolve().relative_to(ROOT))
            lines[rel] = {ln: sorted(ctxs) for ln, ctxs in data.contexts_by_lineno(f).items()}
        excl = {e: t - _children.get(e, 0.0) for e, t in _incl.items()}
        excl.update({t: d - _children.get(t, 0.0) for t, d in _durations.items()})
        out = {"lines": lines, "uses": {k: sorted(v) for k, v in _uses.items()}, "exclusive": excl,
               "durations": _durations, "failed": sorted(_failed)}
        Path(os.environ["MUTATION_OUT"]).write_text(json.dumps(out))


# ---- mutate mode -------------------------------------------------------------------------------
def _code_of(code: types.CodeType, qualname: str) -> types.CodeType:
    found = []

    def walk(c):
        for k in c.co_consts:
            if isinstance(k, types.CodeType):
                if k.co_qualname == qualname:
                    found.append(k)
                walk(k)
    walk(code)
    if len(found) != 1:
        raise LookupError(f"{len(found)} code objects named {qualname}")
    return found[0]


def _live_functions(filename: str, qualname: str) -> list[types.FunctionType]:
    """Every function object of the imported package running that code (decorators included)."""
    return [o for o in gc.get_objects() if isinstance(o, types.FunctionType)
            and o.__code__.co_filename == filename and o.__code__.co_qualname == qualname]


class _Job:
    def __init__(self, mutant: dict, pid: int, fd: int | None, proc, timeout: float):
        self.mutant, self.pid, self.fd, self.proc = mutant, pid, fd, proc
        self.t0 = time.perf_counter()
        self.deadline = self.t0 + timeout

    def poll(self) -> int | None:
        if self.proc is not None:
            return self.proc.poll()
        pid, status = os.waitpid(self.pid, os.WNOHANG)
        return None if pid == 0 else os.waitstatus_to_exitcode(status)

    def kill(self) -> None:
        try:
            os.killpg(self.pid, signal.SIGKILL)  # the child and any process it forked (its own group)
        except ProcessLookupError:
            pass
        if self.proc is not None:
            self.proc.wait()
        else:
            os.waitpid(self.pid, 0)


def _swap_code(source_code: types.CodeType, qualname: str, functions: list) -> None:
    new = _code_of(source_code, qualname)
    for f in functions:
        f.__code__ = new


def _rebind(module_path: str, source: str, rebind: dict) -> None:
    """Apply a module-level mutant in the live package (mutants.py docstring: ``rebind``)."""
    mod = importlib.import_module(module_path[:-3].replace("/", "."))
    filename = str(ROOT / module_path)
    tree = ast.parse(source)
    ns = vars(mod)
    if rebind["kind"] == "assign":
        body = [s for s in tree.body[rebind["stmt"]:] if isinstance(s, (ast.Assign, ast.AnnAssign, ast.AugAssign))]
        before = dict(ns)
        exec(compile(ast.Module(body=body, type_ignores=[]), filename, "exec"), ns)  # noqa: S102 - our own source
        changed = {n: old for n, old in before.items() if ns.get(n) is not old}
        for other in list(sys.modules.values()):  # names other modules imported from this one
            name = getattr(other, "__name__", None) or ""
            if other is mod or not name.startswith(("pipeline", "tests", "conftest")):
                continue
            d = vars(other)
            for n, old in changed.items():
                if n in d and d[n] is old:
                    d[n] = ns[n]
        return
    node: ast.AST = tree
    for part in rebind["path"]:
        node = next(s for s in node.body if isinstance(s, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))  # type: ignore[attr-defined]
                    and s.name == part)
    fn = copy.copy(node)
    fn.decorator_list = []  # type: ignore[attr-defined]
    scratch = dict(ns)
    exec(compile(ast.Module(body=[fn], type_ignores=[]), filename, "exec"), scratch)  # noqa: S102
    new = scratch[fn.name]  # type: ignore[attr-defined]
    live = _live_functions(filename, ".".join(rebind["path"]))
    if not live:
        raise LookupError("no live function")
    for f in live:
        f.__defaults__, f.__kwdefaults__ = new.__defaults__, new.__kwdefaults__


def _child(items: list, apply, w: int) -> None:
    """In the forked child: apply the mutant, run the tests, exit 0 (all pass) or 1 (a failure)."""
    from _pytest.runner import runtestprotocol

    os.setpgid(0, 0)
    try:   # die with the parent (Linux): a killed run leaves no test running
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass
    null = os.open(os.devnull, os.O_RDWR)
    os.dup2(null, 1)
    os.dup2(null, 2)
    try:
        apply()
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which re-runs by re-import
        os.write(w, f"patch: {exc}".encode())
        os._exit(3)
    for k, item in enumerate(items):
        reports = runtestprotocol(item, log=False, nextitem=items[k + 1] if k + 1 < len(items) else None)
        if any(r.failed for r in reports):
            os.write(w, item.nodeid.encode())
            os._exit(1)
    os._exit(0)


def _reimport_job(m: dict, source: str, slot_root: Path, timeout: float) -> _Job:
    (slot_root / m["module"]).write_text(source)
    env = dict(os.environ, PYTHONPATH=str(slot_root), MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1",
               MUTATION_MODE="")
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-rfE", "-p", "no:cacheprovider", *m["tests"]]
    log = open(slot_root / ".mutant.log", "w")
    proc = subprocess.Popen(cmd, cwd=slot_root, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    log.close()
    return _Job(m, proc.pid, None, proc, timeout)


def _first_failure(log: Path) -> str:
    """The first FAILED/ERROR node id in a pytest -rfE summary (or its last line)."""
    text = log.read_text(errors="replace") if log.exists() else ""
    for line in text.splitlines():
        if line.startswith(("FAILED ", "ERROR ")):
            return line.split(" ", 1)[1].split(" - ")[0]
    return text.strip().splitlines()[-1][:200] if text.strip() else ""


if MODE == "mutate":
    @pytest.hookimpl(tryfirst=True)
    def pytest_runtestloop(session):
        from mutants import mutants_of

        plan = json.loads(Path(os.environ["MUTATION_PLAN"]).read_text())
        out = open(os.environ["MUTATION_OUT"], "a")
        jobs_max = int(os.environ.get("MUTATION_JOBS", "2"))
        slots = [Path(p) for p in json.loads(os.environ["MUTATION_SLOTS"])]  # repository copies (re-import)
        by_id = {it.nodeid: it for it in session.items}
        sources: dict[str, list[str]] = {}
        live: dict[tuple[str, str], list] = {}
        pending = list(plan["mutants"])
        running: list[_Job] = []
        free_slots = list(slots)
        n_total, n_done = len(pending), 0
        for mod in sorted({m["module"] for m in pending}):  # live function objects to patch, even of
            importlib.import_module(mod[:-3].replace("/", "."))  # modules the tests import lazily

        def source_of(m):
            if m["index"] < 0:                 # a control: the unmutated module
                return (ROOT / m["module"]).read_text()
            if m["module"] not in sources:
                sources[m["module"]] = [s for _, s in mutants_of(m["module"], ROOT)]
            return sources[m["module"]][m["index"]]

        def fork_job(m, apply) -> _Job:
            """A forked child that applies the mutant (``apply()``) and runs its tests."""
            items = [by_id[t] for t in m["tests"] if t in by_id]
            r, w = os.pipe()
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
            if pid == 0:
                os.close(r)
                _child(items, apply, w)
            os.close(w)
            return _Job(m, pid, r, None, m["timeout"])

        killers: dict[tuple, list[str]] = {}  # (module, function) -> tests that killed its mutants

        def start(m):
            timeout = m["timeout"]
            # the same tests, those that killed this function's mutants first, then the module's
            past = killers.get((m["module"], tuple(m["scope"] or ())), []) + killers.get((m["module"],), [])
            if past:
                first = list(dict.fromkeys(t for t in past if t in m["tests"]))
                m["tests"] = first + [t for t in m["tests"] if t not in first]
            if m["how"] == "patched":
                qual = ".".join(m["scope"])
                fn_key = (m["module"], qual)
                if fn_key not in live:
                    live[fn_key] = _live_functions(str(ROOT / m["module"]), qual)
                if live[fn_key]:
                    code = compile(source_of(m), str(ROOT / m["module"]), "exec")
                    return fork_job(m, lambda: _swap_code(code, qual, live[fn_key]))
                m["how"] = "reimport"          # no live function (never imported): re-import instead
            if m["how"] == "rebind":
                src = source_of(m)
                return fork_job(m, lambda: _rebind(m["module"], src, m["rebind"]))
            if not free_slots:
                pending.insert(0, m)
                return None
            slot = free_slots.pop()
            job = _reimport_job(m, source_of(m), slot, timeout)
            job.slot = slot  # type: ignore[attr-defined]
            return job

        def finish(job: _Job, code: int | None):
            nonlocal n_done
            m = job.mutant
            msg = ""
            if job.fd is not None:
                msg = os.read(job.fd, 1 << 16).decode(errors="replace") if code is not None else ""
                os.close(job.fd)
            if hasattr(job, "slot"):
                msg = _first_failure(job.slot / ".mutant.log")
                (job.slot / m["module"]).write_text((ROOT / m["module"]).read_text())
                free_slots.append(job.slot)
            if code is None:
                status = "timeout"
            elif code == 0:
                status = "survived"
            elif code == 1 or (m["how"] == "reimport" and code == 2):
                status = "killed"   # a test failed (2: the mutated module does not even import)
            elif code < 0:
                status, msg = "killed", f"crashed (signal {-code})"  # e.g. a segfault in the solver
            elif code == 3 and m["how"] in ("patched", "rebind"):
                m["how"] = "reimport"
                pending.insert(0, m)
                return
            else:
                status = "error"
            n_done += 1
            if status == "killed" and msg and not m.get("control"):
                killers.setdefault((m["module"], tuple(m["scope"] or ())), []).insert(0, msg)
                killers.setdefault((m["module"],), []).insert(0, msg)
            rec = dict(m, status=status, seconds=round(time.perf_counter() - job.t0, 2), killed_by=msg if status == "killed" else "")
            rec.pop("tests", None)
            out.write(json.dumps(rec) + "\n")
            out.flush()
            print(f"[{n_done}/{n_total}] {m['module']}:{m['line']} {m['op']:16s} {status:8s} "
                  f"{rec['seconds']:6.1f} s  {m['how']}", file=sys.__stderr__, flush=True)

        signal.signal(signal.SIGTERM, _interrupt)
        try:
            _loop(pending, running, jobs_max, start, finish)
        finally:
            for job in running:
                job.kill()
            out.close()
        return True


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _loop(pending: list, running: list, jobs_max: int, start, finish) -> None:
    """Keep ``jobs_max`` mutants running; end those past their deadline (a timeout)."""
    while pending or running:
        while pending and len(running) < jobs_max:
            job = start(pending.pop(0))
            if job is None:
                break
            running.append(job)
        time.sleep(0.01)
        for job in list(running):
            code = job.poll()
            if code is None and time.perf_counter() > job.deadline:
                job.kill()
                running.remove(job)
                finish(job, None)
            elif code is not None:
                running.remove(job)
                finish(job, code)
