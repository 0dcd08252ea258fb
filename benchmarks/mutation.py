"""Mutation testing of the numerical core: how many deliberately planted bugs do the tests catch?

    pip install -e '.[mutation]'                          # coverage.py (used by the first phase)
    python benchmarks/mutation.py                         # the whole core (resumable; see "Cost" below)
    python benchmarks/mutation.py pipeline/control/laws.py pipeline/spec/units.py
    python benchmarks/mutation.py --recheck               # only what is not killed (and changed modules)
    python benchmarks/mutation.py --verify-equivalents    # also the survivors recorded as equivalent
    python benchmarks/mutation.py --report-only           # re-render results/mutation.md

Every mutant is one small change of one module (operators in benchmarks/mutants.py: mutmut's
classic set). It is *killed* when a test fails, *survives* when its tests pass, *times out*
when they hang (3 x their unmutated time + 10 s: detected, as PIT and Stryker count a hang),
and has *no tests* when no test runs its line (counted as survived). Score = (killed + timed
out) / all but errors.

Two phases, as mutmut 3 does them, in a self-contained runner:

1. **coverage** (one pytest run of TESTS under coverage.py, 7-12 min; ``--coverage-jobs 2`` splits
   it in two processes balanced by the files' earlier cost: measured 9.0 instead of 11.5 min,
   the same 4260 covered lines, but each test's cost measured ~1/3 higher under the shared
   cores and shared results computed once per process): which tests run each line.
   Results that tests share through ``lru_cache`` (a shipped problem solved once per session)
   count for every test that uses them. Cached in ``.mutation/`` until a source file changes.
2. **mutate**: the tests are collected once, in a process that imports the unmutated package.
   Each mutant runs in a forked child that swaps the mutated function's code object in and runs
   only the tests that cover its line, cheapest first (their cost measured in phase 1, shared
   cached results counted once), until one fails or ``--budget`` seconds of tests have run; a test
   that killed the same mutation before (results/mutation.json) runs first.
   Two children at a time. A mutated module-level assignment or default value is re-executed in
   the child instead; class bodies, decorators and code run at import get a fresh pytest process
   on a copy of the repository holding the mutated file.

The budget makes a survivor mean "no test within the budget caught it": the report says how many
of its covering tests ran. Results: results/mutation.json (one record per mutant) and
results/mutation.md (per module: mutants, killed, survived, timed out, score; every survivor with
its line and a reason from REASONS, else "not yet killed"). Not part of .ci/run.

Survivors that results/mutation.json records with a reason in mutation_reasons.REASONS (same
line text, mutation and column) are recorded again without being run; a changed line is a new key
and runs. ``--verify-equivalents`` runs them too.

Cost, measured on 2 cores (AMD EPYC; the same machine ran .ci/run in 5 to 11 min depending on the hour):
- **A full pass from a fresh clone: 21 min** (2026-12-24, session 14, /usr/bin/time: 21:06 wall, 183 % CPU,
  5.8 GB peak; 3958 mutants and 64 controls, a new module of 256 mutants among them). It left 165
  not yet killed, in the new lines; tests written for them and three ``--recheck`` runs (8.8, 5.0
  and 4.8 min) give the committed results/mutation.{md,json}: 4574 mutants, 0 not yet killed.
- The pass before: 15 min (2026-12-24, /usr/bin/time: 14:42 wall, 189 % CPU,
  5.5 GB peak; 3659 mutants and 61 controls after the coverage phase). It left 4 mutants of a new
  loop not yet killed; a test written for them and ``--recheck`` (4.5 min) give the committed
  results/mutation.{md,json}: 4234 mutants, 0 not yet killed.
- The pass before: 19 min (2026-12-22, 19:08
  wall, 186 % CPU, 4.5 GB peak; coverage 4.4 min, 3579 mutants and 59 controls 14.2 min, 0 not yet
  killed). The machine was faster at that hour
  (.ci/run's tests 4.5 min); the same command earlier that day, before the cheap tests below and
  the runner fix, took 31 min:
- The earlier pass from a fresh clone: 31 min (``python benchmarks/mutation.py --coverage-jobs 2``,
  2026-12-22, /usr/bin/time: 31:08 wall, 185 % CPU, 3.3 GB peak). Coverage 8.9 min (552 + 301
  tests in two processes), then 3579 mutants and 59 controls in 21.4 min. The 633 survivors that
  results/mutation.json records with a reason were recorded, not run (``--verify-equivalents`` runs
  them). Before the cheap-probe rule a pass spent 27 min of test time on 135 mutants killed only by
  one 12 s end-to-end run (the UR5 within its velocity limits); cheap tests written for those lines
  now kill 131 of them in 69 s in all. (That pass let a probe crowd out a slow known killer, so 8
  mutants survived that had been killed; the cheapest known killer now always runs, which would
  have added about 3 min. Cheap tests for those 8 have been written since.)
- Earlier, without the known-equivalent skip and the probes: 62 min (session 10's machine, coverage
  7.2 min, 4155 mutants and controls 53.8 min). Rechecks and module subsets are the everyday use.

mutmut itself (``pip install mutmut``) is not used: its trampolined copy of every function
changes the call overhead of the CasADi-heavy core, its runner re-forks per test instead of per
mutant, and it has no notion of results shared through caches.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mutants import Mutant, count, mutants_of  # noqa: E402
from mutation_reasons import REASONS  # noqa: E402  (survivors inspected by hand)

ROOT = Path(__file__).resolve().parent.parent
JOBS = {"coverage": 1}  # pytest processes of the coverage phase (--coverage-jobs)
OUT_JSON = ROOT / "results" / "mutation.json"
OUT_MD = ROOT / "results" / "mutation.md"
CACHE = ROOT / ".mutation"
STORE = Path(os.environ.get("MUTATION_STORE", CACHE / "results.jsonl"))  # every result so far, one JSON
# record per line (resumable); MUTATION_STORE=elsewhere for a trial run that must not count

# the numerical core (issue 14: robots, control, optimal, sim, spec/units)
# (cheapest tests first: an interrupted run has measured the most modules)
MODULES = ["pipeline/spec/units.py"] + [str(p.relative_to(ROOT)) for pkg in ("sim", "robots", "control", "optimal")
                                        for p in sorted((ROOT / "pipeline" / pkg).glob("*.py")) if p.name != "__init__.py"]
# every test but the packaging (builds a wheel) and browser ones: they check no numbers
TESTS = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "tests").glob("test_*.py")
               if p.name not in ("test_packaging.py", "test_browser.py"))

# ---- phase 1: coverage -------------------------------------------------------------------------
def _hash(paths) -> str:
    h = hashlib.sha256()
    for p in paths:
        h.update(str(p.relative_to(ROOT)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _fingerprint() -> str:
    """What every test's coverage depends on: the package, the problems, the shared test code."""
    shared = [p for p in sorted((ROOT / "tests").rglob("*.py")) if not p.name.startswith("test_")]
    return _hash(sorted((ROOT / "pipeline").rglob("*.py")) + sorted((ROOT / "problems").glob("*.yaml")) + shared) \
        + hashlib.sha256(json.dumps(MODULES).encode()).hexdigest()[:4]


def _env(**extra: str) -> dict[str, str]:
    path = os.pathsep.join([str(ROOT / "benchmarks"), str(ROOT)])
    return dict(os.environ, PYTHONPATH=path, MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1", **extra)


def _run(cmd: list[str], env: dict[str, str], log) -> int:
    """A child pytest in its own session; Ctrl-C / SIGTERM here end it and all it started."""
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, start_new_session=True)
    _CHILDREN.add(proc)
    try:
        return proc.wait()
    except BaseException:
        os.killpg(proc.pid, signal.SIGTERM)  # the plugin then kills the mutants it runs
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        raise
    finally:
        _CHILDREN.discard(proc)


_CHILDREN: set = set()  # the running child pytest processes (the coverage phase runs several from threads)


def _coverage_run(tests: list[str], tag: str, log) -> dict:
    tmp = CACHE / f"coverage-{tag}.tmp"
    t0 = time.perf_counter()
    log(f"coverage: running {len(tests)} test files once under coverage.py ...")
    code = _run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "mutation_plugin", *tests],
                _env(MUTATION_MODE="coverage", MUTATION_FILES=json.dumps(MODULES), MUTATION_OUT=str(tmp),
                     MUTATION_RUN=tag), log)
    if not tmp.exists():
        raise SystemExit(f"coverage phase wrote nothing (pytest exit {code})")
    data = json.loads(tmp.read_text())
    tmp.unlink()
    log(f"coverage: {time.perf_counter() - t0:.0f} s, {len(data['durations'])} tests, "
        f"{len(data['failed'])} failing (never used to kill)")
    return data


def _file_seconds() -> dict[str, float]:
    """Seconds each test file took in the newest coverage map here, else as results/mutation.json
    recorded them (committed: a fresh clone balances its first coverage phase with them)."""
    maps = sorted(CACHE.glob("coverage-*-all.json"), key=lambda q: q.stat().st_mtime) if CACHE.exists() else []
    if maps:
        out: dict[str, float] = {}
        for t, sec in json.loads(maps[-1].read_text())["durations"].items():
            out[t.split("::")[0]] = out.get(t.split("::")[0], 0.0) + sec
        return out
    return _previous()["meta"].get("file_seconds", {})


def _previous() -> dict:
    """results/mutation.json as committed (or last written): {"meta": ..., "mutants": [...]}."""
    return json.loads(OUT_JSON.read_text()) if OUT_JSON.exists() else {"meta": {}, "mutants": []}


def _coverage_parallel(tests: list[str], tag: str, log, jobs: int) -> dict:
    """Phase 1 as ``jobs`` pytest processes at once on test files balanced by their earlier cost
    (greedy, longest first); the maps merge as an incremental re-run's do. A result shared through
    a cache is then computed once per process that needs it, and is counted in each."""
    from concurrent.futures import ThreadPoolExecutor

    cost = _file_seconds()
    groups: list[list[str]] = [[] for _ in range(jobs)]
    load = [0.0] * jobs
    for t in sorted(tests, key=lambda t: (-cost.get(t, 1.0), t)):
        k = load.index(min(load))
        groups[k].append(t)
        load[k] += cost.get(t, 1.0)
    groups = [g for g in groups if g]
    with ThreadPoolExecutor(len(groups)) as ex:
        try:
            parts = list(ex.map(lambda kg: _coverage_run(kg[1], f"{tag}p{kg[0]}", log), enumerate(groups)))
        except BaseException:  # Ctrl-C / SIGTERM reach this thread only: end the children the workers wait on
            for proc in list(_CHILDREN):
                os.killpg(proc.pid, signal.SIGTERM)
            raise
    data = dict(parts[0], files={})
    for g, part in zip(groups[1:], parts[1:]):
        data = _merge(data, dict(part, files={}), set(g))
    return data


def _merge(old: dict, new: dict, files: set[str]) -> dict:
    """``old`` with the tests of ``files`` replaced by ``new``'s (cache entries are tagged per run)."""
    gone = lambda ctx: ctx.split("::")[0] in files  # noqa: E731 - a test of a re-run file
    lines = {m: {ln: [c for c in cs if not gone(c)] for ln, cs in ls.items()} for m, ls in old["lines"].items()}
    for m, ls in new["lines"].items():
        for ln, cs in ls.items():
            lines.setdefault(m, {}).setdefault(ln, [])
            lines[m][ln] = sorted(set(lines[m][ln]) | set(cs))
    keep = lambda d: {k: v for k, v in d.items() if not gone(k)}  # noqa: E731
    return {"lines": lines, "uses": {**keep(old["uses"]), **new["uses"]},
            "exclusive": {**keep(old["exclusive"]), **new["exclusive"]},
            "durations": {**keep(old["durations"]), **new["durations"]},
            "failed": sorted({t for t in old["failed"] if not gone(t)} | set(new["failed"])), "files": new["files"]}


def coverage_map(tests: list[str], log) -> dict:
    """Phase 1, cached per state of the package: only test files changed since are run again."""
    CACHE.mkdir(exist_ok=True)
    fp = _fingerprint()
    which = "all" if tests == TESTS else hashlib.sha256(json.dumps(sorted(tests)).encode()).hexdigest()[:8]
    path = CACHE / f"coverage-{fp}-{which}.json"  # a trial on a few test files keeps its own map
    hashes = {t: _hash([ROOT / t]) for t in tests}
    old = json.loads(path.read_text()) if path.exists() else None
    if old is not None and "files" in old:
        stale = sorted(t for t in tests if old["files"].get(t) != hashes[t])
        dropped = set(old["files"]) - set(tests)
        if not stale and not dropped:
            log(f"coverage: reusing {path.relative_to(ROOT)}")
            return old
        new = _coverage_run(stale, f"r{len(old['files'])}{int(time.time())}", log) if stale else \
            {"lines": {}, "uses": {}, "exclusive": {}, "durations": {}, "failed": []}
        new["files"] = hashes
        data = _merge(old, new, set(stale) | dropped)
        log(f"coverage: {len(stale)} changed test files re-run, the rest reused")
    else:
        data = _coverage_parallel(tests, "r0", log, JOBS["coverage"])
        data["files"] = hashes
    path.write_text(json.dumps(data))
    return data


# ---- test selection ----------------------------------------------------------------------------
class Selector:
    """Which tests cover a line, and at what cost each, given the shared cached results."""

    def __init__(self, cov: dict):
        self.cov = cov
        self.excl = cov["exclusive"]
        uses = cov["uses"]
        failed = set(cov["failed"])
        self.tests = [t for t in cov["durations"] if t not in failed]
        self.closure: dict[str, set[str]] = {}
        for t in self.tests:
            seen: set[str] = set()
            todo = list(uses.get(t, ()))
            while todo:
                e = todo.pop()
                if e not in seen:
                    seen.add(e)
                    todo += uses.get(e, ())
            self.closure[t] = seen
        self.users: dict[str, set[str]] = {}
        for t, es in self.closure.items():
            for e in es:
                self.users.setdefault(e, set()).add(t)
        self.cost = {t: self.excl.get(t, 0.0) + sum(self.excl.get(e, 0.0) for e in self.closure[t])
                     for t in self.tests}
        self.ok = set(self.tests)
        self.module_users: dict[str, set[str]] = {}

    def _tests_of(self, contexts) -> set[str]:
        out: set[str] = set()
        for ctx in contexts:
            if ctx.startswith("cache:"):
                out |= self.users.get(ctx, set())
            elif ctx in self.ok:
                out.add(ctx)
        return out

    def covering(self, module: str, first: int, last: int) -> tuple[set[str], bool]:
        """(tests running any line first..last, whether any of those lines runs at import).

        A line run only at import (a module-level table, a default value) is covered by every
        test that runs any line of the module: each of those uses what the import built."""
        lines = self.cov["lines"].get(module, {})
        ctxs = {c for ln in range(first, last + 1) for c in lines.get(str(ln), ())}
        out = self._tests_of(ctxs - {""})
        if not out and "" in ctxs:
            if module not in self.module_users:
                self.module_users[module] = self._tests_of({c for cs in lines.values() for c in cs} - {""})
            out = self.module_users[module]
        return out, "" in ctxs

    def pick(self, tests: set[str], budget: float, first: list[str] | tuple = ()) -> tuple[list[str], float]:
        """Cheapest first, each cached result paid once, until the budget is spent (at least one);
        the tests in ``first`` (those that killed the same mutation before) go ahead of the rest,
        covering or not (a kill is a kill: the coverage of a module-level line, which runs at
        import, says little about which tests read it), behind only the covering tests that cost
        under 1/10 of the cheapest of them (at most half its cost in all): a cheap test written
        since the last run gets its chance before a slow end-to-end killer. The cheapest known
        killer runs whatever the budget."""
        chosen: list[str] = []
        paid: set[str] = set()
        total = 0.0
        # known killers cheapest first (a line's text may recur in the module: its killers merge)
        ahead = sorted((t for t in dict.fromkeys(first) if t in self.ok), key=lambda t: (self.cost[t], t))
        rest = sorted(tests - set(ahead), key=lambda t: (self.cost[t], t))
        if ahead:  # covering tests far cheaper than the known killer probe first (a test added since may kill)
            k_cost, spent, probes = self.cost[ahead[0]], 0.0, []
            for t in rest:
                if self.cost[t] > k_cost / 10 or spent + self.cost[t] > k_cost / 2:
                    break
                probes.append(t)
                spent += self.cost[t]
            rest = probes + ahead + rest[len(probes):]
        must = ahead[0] if ahead else None  # the cheapest known killer runs whatever the budget
        for t in rest:
            marginal = self.excl.get(t, 0.0) + sum(self.excl.get(e, 0.0) for e in self.closure[t] - paid)
            if chosen and total + marginal > budget and t != must:
                continue
            chosen.append(t)
            paid |= self.closure[t]
            total += marginal
        return chosen, total


def _killers() -> dict[tuple[str, str, str, int], list[str]]:
    """(module, source line, mutation, column) -> the tests that killed it in earlier runs (results/mutation.json,
    committed, then the local store): run first, a kill usually costs one test instead of a budget's worth."""
    out: dict[tuple[str, str, str, int], list[str]] = {}
    records = _previous()["mutants"]
    if STORE.exists():
        for line in STORE.read_text().splitlines():
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    for r in reversed(records):  # the latest kill first
        if r.get("status") == "killed" and r.get("killed_by"):
            out.setdefault((r["module"], r["original"], r["op"], r["col"]), []).append(r["killed_by"])
    return out


def _known_equivalents() -> set[tuple[str, str, str, int]]:
    """(module, source line, mutation, column) of every survivor of results/mutation.json that has a
    reason in REASONS. A reason is keyed by the line's text, so a changed line is a new key and runs
    again; ``--verify-equivalents`` runs them all."""
    return {(r["module"], r["original"], r["op"], r["col"]) for r in _previous()["mutants"]
            if r["status"] in _NOT_KILLED and (r["module"], r["original"], r["op"]) in REASONS}


def plan(modules: list[str], sel: Selector, budget: float, max_mutants: int | None) -> tuple[list[dict], list[Mutant]]:
    runs, untested = [], []
    killers = _killers()
    for mod in modules:
        for m, _ in mutants_of(mod, ROOT)[:max_mutants]:
            tests, at_import = sel.covering(mod, m.first_line, m.end_line)
            readers = (m.rebind or {}).get("readers") or []
            if readers:  # a module-level value: the tests running the functions that read it
                near = set().union(*(sel.covering(mod, a, b)[0] for a, b in readers))
                tests = near or tests
            m.tests_covering = len(tests)
            if not tests:
                m.status = "no tests"
                untested.append(m)
                continue
            chosen, cost = sel.pick(tests, budget, killers.get((mod, m.original, m.op, m.col), ()))
            m.tests_run = len(chosen)
            m.how = ("patched" if m.scope is not None and not at_import
                     else "rebind" if m.rebind is not None else "reimport")
            rec = asdict(m)
            rec.update(tests=chosen, cost=cost, timeout=3 * cost + (10 if m.how == "patched" else 30))
            runs.append(rec)
    # controls: the unmutated module, run exactly as the first mutant of each kind (must pass)
    for mod in modules:
        for how in ("patched", "rebind", "reimport"):
            first = next((r for r in runs if r["module"] == mod and r["how"] == how and not r.get("control")), None)
            if first is not None:
                runs.insert(0, dict(first, index=-1, op="none (control)", control=True))
    return runs, untested


# ---- phase 2: mutate ---------------------------------------------------------------------------
def _copy_tree(dst: Path) -> None:
    ignore = shutil.ignore_patterns(".git", "__pycache__", ".pytest_cache", "*.egg-info", ".ci-venv",
                                    ".mutation", "build", "dist")
    shutil.copytree(ROOT, dst, ignore=ignore, dirs_exist_ok=True)  # results/ too: tests compare with it


def mutate(runs: list[dict], jobs: int, log) -> None:
    """Run the planned mutants; each result is appended to STORE as it comes."""
    if not runs:
        return
    files = sorted({t.split("::")[0] for r in runs for t in r["tests"]})
    with tempfile.TemporaryDirectory(prefix="mutation-") as tmp:
        slots = []  # a patched mutant may turn out to need a re-import: always ready
        for k in range(jobs):
            slots.append(Path(tmp) / f"repo{k}")
            _copy_tree(slots[-1])
        plan_path, out_path = Path(tmp) / "plan.json", STORE
        plan_path.write_text(json.dumps({"mutants": runs}))
        log(f"mutate: at most {sum(r['cost'] for r in runs) / jobs / 60:.0f} min of tests if every mutant survived")
        log(f"mutate: {len(runs)} mutants ({sum(r['how'] == 'reimport' for r in runs)} by re-import), "
            f"{len(files)} test files, {jobs} at a time")
        _run([sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", "-p", "mutation_plugin", *files],
             _env(MUTATION_MODE="mutate", MUTATION_PLAN=str(plan_path), MUTATION_OUT=str(out_path),
                  MUTATION_JOBS=str(jobs), MUTATION_SLOTS=json.dumps([str(s) for s in slots])), log)


# ---- report ------------------------------------------------------------------------------------
_NOT_KILLED = ("survived", "no tests")


def _equivalent(r: dict) -> bool:
    return r["status"] in _NOT_KILLED and (r["module"], r["original"], r["op"]) in REASONS


def _score(rs: list[dict]) -> tuple[int, int, int, int, int, int, str, str]:
    """killed, survived, timed out, no tests, errors, equivalent (of the survivors), score, and the
    score without the equivalent mutants (which no test can kill: the usual mutation score)."""
    k = sum(r["status"] == "killed" for r in rs)
    s = sum(r["status"] == "survived" for r in rs)
    t = sum(r["status"] == "timeout" for r in rs)
    n = sum(r["status"] == "no tests" for r in rs)
    e = sum(r["status"] == "error" for r in rs)
    q = sum(_equivalent(r) for r in rs)
    d = k + s + t + n
    pct = lambda a, b: f"{100 * a / b:.1f} %" if b else "-"  # noqa: E731
    return k, s, t, n, e, q, pct(k + t, d), pct(k + t, d - q)


def render(results: list[dict], meta: dict) -> str:
    by_mod: dict[str, list[dict]] = {}
    for r in sorted(results, key=lambda r: (r["module"], r["index"])):
        by_mod.setdefault(r["module"], []).append(r)
    lines = ["# Mutation testing of the numerical core", "",
             "Generated by `python benchmarks/mutation.py` (coverage-guided: each mutant runs the tests that "
             "execute its line, cheapest first, in a forked child with the mutated function swapped in; "
             "details in the script's docstring). Score = (killed + timed out) / (killed + survived + timed out + no tests): "
             "a mutant that makes its tests hang is detected, as PIT and Stryker count it.",
             "", f"Tests: {meta.get('tests', '')}. Budget per mutant: {meta.get('budget', '?')} s of tests "
             "(a survivor ran the covering tests that fit; the table of survivors says how many of how many). "
             f"Test time spent on these results: {meta.get('test_seconds', 0) / 60:.0f} min "
             "(2 cores, 2 mutants at a time; AMD EPYC, see results/benchmarks.md for the machine).", ""]
    if meta.get("controls"):
        lines += [f"Controls (each module's unmutated code run exactly as its mutants are, which must pass): "
                  f"{meta['controls']}.", ""]
    carried = sorted({r["seeded"] for r in results if r.get("seeded")})
    if carried:
        n = sum(bool(r.get("seeded")) for r in results)
        lines += [f"Carried over: {n} of these records come from {', '.join(carried)}, for modules whose source "
                  "has not changed since (same file hash); the rest were measured again.", ""]
    if meta.get("partial"):
        lines += [f"**Partial:** {meta['partial']}", ""]
    lines += ["Equivalent: survivors that no test can kill, each with its reason below (benchmarks/"
              "mutation_reasons.py); the last column leaves them out, as the usual mutation score does."
              + (f" {sum(bool(r.get('not_rerun')) for r in results)} of them were recorded, not run again: "
                 "the same line, mutation and column survived in the previous results with this reason "
                 "(a changed line runs again; `--verify-equivalents` runs them all)."
                 if any(r.get("not_rerun") for r in results) else ""), "",
              "| module | mutants | killed | survived | timed out | no tests | errors | of them equivalent | score "
              "| score without equivalents |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for mod, rs in by_mod.items():
        k, s, t, n, e, q, sc, sq = _score(rs)
        lines.append(f"| `{mod}` | {len(rs)} | {k} | {s} | {t} | {n} | {e} | {q} | {sc} | {sq} |")
    if len(by_mod) > 1:
        k, s, t, n, e, q, sc, sq = _score(results)
        lines.append(f"| **all** | {len(results)} | {k} | {s} | {t} | {n} | {e} | {q} | {sc} | {sq} |")
    lines += ["", "## Mutants not killed", ""]
    surv = [r for mod in by_mod.values() for r in mod if r["status"] in _NOT_KILLED]
    if not surv:
        lines.append("None.")
    else:
        lines += ["| module | line | mutation | source line | status | tests run / covering | reason |",
                  "|---|---:|---|---|---|---:|---|"]
        for r in surv:
            reason = REASONS.get((r["module"], r["original"], r["op"]), "not yet killed")
            src = r["original"].replace("|", "\\|")[:90]
            lines.append(f"| `{r['module']}` | {r['line']} | {r['op']} | `{src}` | {r['status']} | "
                         f"{r.get('tests_run', 0)} / {r.get('tests_covering', 0)} | {reason} |")
    return "\n".join(lines) + "\n"


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _src_hash(module: str) -> str:
    return hashlib.sha256((ROOT / module).read_bytes()).hexdigest()[:12]


_HOWS = ("patched", "rebind", "reimport")


def _store() -> dict[tuple[str, int], dict]:
    """The latest record of every mutant (and control, index -1 / -2) of each module as it is now."""
    now = {m: _src_hash(m) for m in MODULES}
    latest: dict[tuple[str, int], dict] = {}
    if STORE.exists():
        for line in STORE.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:  # a line cut by a hard stop
                continue
            if r.get("src") == now.get(r["module"]):
                key = (r["module"], r["index"] if not r.get("control") else -1 - _HOWS.index(r["how"]))
                latest[key] = r
    return latest


def report(log) -> None:
    latest = _store()
    results = [r for k, r in latest.items() if k[1] >= 0]
    controls = [r for k, r in latest.items() if k[1] < 0]
    bad = [f"{r['module']} ({r['how']}: {r['status']})" for r in controls if r["status"] != "survived"]
    total = {m: count(m, ROOT) for m in MODULES}
    seen = {m: sum(r["module"] == m for r in results) for m in MODULES}
    missing = [f"{m} ({total[m] - seen[m]} of {total[m]})" for m in MODULES if seen[m] < total[m]]
    budgets = sorted({r.get("budget") for r in results if r.get("budget") is not None})
    meta = {"controls": f"{len(controls) - len(bad)} of {len(controls)} passed"
                        + (f" (failed: {', '.join(bad)})" if bad else ""),
            "tests": "all of tests/ but test_packaging.py and test_browser.py",
            "budget": ", ".join(f"{b:g}" for b in budgets) or "?",
            "partial": f"not yet measured: {', '.join(missing)}" if missing else "",
            "test_seconds": round(sum(r.get("seconds", 0.0) for r in results + controls)),
            "file_seconds": {t: round(v, 1) for t, v in sorted(_file_seconds().items())}}
    if bad:
        log(f"CONTROL FAILED: the unmutated code did not pass its tests in {', '.join(bad)}")
    slim = [{k: v for k, v in r.items() if k not in ("tests", "timeout", "cost", "src", "scope")} for r in results]
    for r in slim:
        if _equivalent(r):
            r["equivalent"] = REASONS[(r["module"], r["original"], r["op"])]
    OUT_JSON.write_text(json.dumps({"meta": meta, "mutants": sorted(slim, key=lambda r: (r["module"], r["index"]))},
                                   indent=0) + "\n")
    OUT_MD.write_text(render(slim, meta))
    log(f"wrote {OUT_MD.relative_to(ROOT)}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("modules", nargs="*", help="modules to mutate (default: the whole core, MODULES)")
    ap.add_argument("--budget", type=float, default=5.0, help="seconds of (unmutated) test time per mutant")
    ap.add_argument("--jobs", type=int, default=2, help="mutants run at once")
    ap.add_argument("--coverage-jobs", type=int, default=1,
                    help="pytest processes of a full coverage phase (2: 9.0 instead of 11.5 min here, but the "
                         "tests' measured costs come out ~1/3 higher, so fewer fit in a mutant's budget)")
    ap.add_argument("--max-mutants", type=int, default=None, help="first N mutants per module (a smoke run)")
    ap.add_argument("--tests", nargs="+", default=TESTS, help="test files (default: TESTS)")
    ap.add_argument("--recheck", action="store_true", help="run again the mutants not killed last time")
    ap.add_argument("--fresh", action="store_true", help="forget earlier results of these modules")
    ap.add_argument("--verify-equivalents", action="store_true",
                    help="run the survivors with a recorded reason too (by default they are recorded as before)")
    ap.add_argument("--coverage-only", action="store_true", help="phase 1 only (fills the cache)")
    ap.add_argument("--report-only", action="store_true", help="re-render results/mutation.{md,json} from .mutation/")
    args = ap.parse_args(argv)
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    if args.report_only:
        report(log)
        return 0
    signal.signal(signal.SIGTERM, _interrupt)  # SIGTERM unwinds like Ctrl-C: children killed, copies removed
    unknown = [m for m in args.modules if m not in MODULES]
    if unknown:
        raise SystemExit(f"not in the numerical core (MODULES): {', '.join(unknown)}")
    modules = args.modules or MODULES
    t0 = time.perf_counter()
    JOBS["coverage"] = max(1, args.coverage_jobs)
    sel = Selector(coverage_map(args.tests, log))
    if args.coverage_only:
        return 0
    latest = {} if args.fresh else _store()
    # a kill stands; "no tests" is re-planned against the current coverage map every time
    keep = lambda r: r["status"] == "killed" or (not args.recheck and r["status"] != "no tests")  # noqa: E731
    runs, untested = plan(modules, sel, args.budget, args.max_mutants)
    todo = [r for r in runs if r.get("control") or not ((r["module"], r["index"]) in latest
                                                        and keep(latest[(r["module"], r["index"])]))]
    untested = [m for m in untested if not ((m.module, m.index) in latest and keep(latest[(m.module, m.index)]))]
    known = set() if args.verify_equivalents else _known_equivalents()
    equivalent = [r for r in todo if not r.get("control") and (r["module"], r["original"], r["op"], r["col"]) in known]
    todo = [r for r in todo if r.get("control") or (r["module"], r["original"], r["op"], r["col"]) not in known]
    if len(todo) == sum(bool(r.get("control")) for r in todo):
        todo = []   # nothing left to measure: no controls either
    log(f"plan: {len(runs)} mutants with tests, {len(todo)} to run (the rest measured before), "
        f"{len(untested)} without tests, {len(equivalent)} known equivalent (not run: --verify-equivalents)")
    src = {m: _src_hash(m) for m in modules}
    with open(STORE, "a") as f:
        for m in untested:
            f.write(json.dumps(dict(asdict(m), src=src[m.module], budget=args.budget)) + "\n")
        for r in equivalent:  # a survivor whose reason was read against this very line: recorded, not re-run
            f.write(json.dumps(dict(r, status="survived", seconds=0.0, tests_run=0, killed_by="", not_rerun=True,
                                    src=src[r["module"]], budget=args.budget)) + "\n")
    for r in todo:
        r.update(src=src[r["module"]], budget=args.budget)
    try:
        mutate(todo, args.jobs, log)
    finally:
        report(log)
        log(f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
