"""Mutation testing of the numerical core: how many deliberately planted bugs do the tests catch?

    python benchmarks/mutation.py                                   # every module of MODULES (long)
    python benchmarks/mutation.py pipeline/spec/units.py pipeline/control/laws.py
    python benchmarks/mutation.py --report-only                     # re-render results/mutation.md

A small self-contained runner (no mutmut): each module is parsed with ``ast``, and one mutation
at a time is applied to a copy of the repository in a temporary folder (``PYTHONPATH`` points
there, the working tree is never touched), then the module's test subset (``TESTS``) runs with
``pytest -x`` under a timeout (3 x the unmutated run + 10 s). A mutant is *killed* when the tests
fail, *survives* when they pass, *timed out* when they hang. Operators (mutmut's classic set):

    +  <-> -        *  <-> /        ** -> *        //  -> /        %  -> *
    <  <-> <=       >  <-> >=       == <-> !=      is  <-> is not  in <-> not in
    and <-> or      not x -> x      -x -> x        True <-> False
    integer n -> n + 1              float x -> 2 x (0.0 -> 1.0)

Docstrings, f-strings, string constants, annotations and ``__all__`` are left alone.
Results go to results/mutation.json (raw) and results/mutation.md (per module: mutants,
killed, survived, timed out, score; every survivor with its line and a reason from REASONS:
equivalent, or not yet killed). Not part of .ci/run: one mutant costs one pytest start
(~2-10 s), so the whole core takes hours; run the modules you changed.

mutmut (``pip install mutmut``, 3.x: ``mutmut run`` / ``mutmut results`` with ``[tool.mutmut]``
in pyproject.toml) is the general tool; it is not used here because its trampolined copies of
every function change the call overhead of the CasADi-heavy core and its forked runner
competes with the pipeline's own forked multi-start.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT_JSON = ROOT / "results" / "mutation.json"
OUT_MD = ROOT / "results" / "mutation.md"

# the numerical core, and the tests that should kill its mutants
MODULES = [
    "pipeline/spec/units.py",
    "pipeline/control/laws.py",
    "pipeline/optimal/baselines.py",
    "pipeline/optimal/pmp.py",
    "pipeline/optimal/bangbang.py",
    "pipeline/optimal/solve.py",
    "pipeline/optimal/direct.py",
    "pipeline/optimal/cubic.py",
    "pipeline/sim/scipy_backend.py",
    "pipeline/sim/casadi_backend.py",
    "pipeline/sim/runs.py",
    "pipeline/sim/trajectory.py",
    "pipeline/robots/textbook.py",
    "pipeline/robots/robot.py",
    "pipeline/robots/chain.py",
]
_CORE_TESTS = ["tests/test_problems.py", "tests/test_mutation_backends.py", "tests/test_mutation_thresholds.py",
               "tests/test_mutation_estimates.py"]
TESTS = {
    "pipeline/spec/units.py": ["tests/test_mutation_units.py", "tests/test_mutation_validation.py",
                               "tests/test_bad_input.py", "tests/test_units_bounds.py"],
    "pipeline/control/laws.py": ["tests/test_mutation_backends.py",
                                 "-k", "2r_arm or exponential or closed_form or on_the_limit or test_gains"],
    "pipeline/optimal/baselines.py": ["tests/test_baselines.py", "tests/test_mutation_thresholds.py"],
    "pipeline/optimal/pmp.py": ["tests/test_pmp.py", "tests/test_mutation_thresholds.py"],
    "pipeline/optimal/bangbang.py": ["tests/test_bangbang.py", "tests/test_mutation_estimates.py"],
    "pipeline/robots/textbook.py": ["tests/test_identities.py", "tests/test_mutation_backends.py"],
    "pipeline/robots/chain.py": ["tests/test_chain_pinocchio.py", "tests/test_chain_problem.py"],
}
DEFAULT_TESTS = _CORE_TESTS

# survivors inspected by hand: (module, line, column, mutation) -> reason (else: "not yet killed")
REASONS: dict[tuple[str, int, int, str], str] = {
    ("pipeline/control/laws.py", 61, 90, "False -> True"):
        "equivalent in the package: the default of `saturate` is never used (pipeline/sim/runs.py, the only "
        "caller, and the tests pass it explicitly)",
    ("pipeline/control/laws.py", 42, 94, "Mult -> Div"):
        "caught as a hang, not a wrong number: `kD / ed` divides by the velocity error, which crosses 0, the closed "
        "loop turns infinitely stiff and DOP853 crawls; counted as not killed",
    ("pipeline/control/laws.py", 40, 53, "Mult -> Div"):
        "caught as a hang, as above (`kD / ed` in computed torque)",
}


@dataclass
class Mutant:
    module: str
    index: int
    line: int
    col: int
    op: str          # e.g. "Add -> Sub"
    original: str    # the source line
    status: str = "" # killed | survived | timeout | error
    seconds: float = 0.0


# ---- operators ---------------------------------------------------------------------------------
_BIN = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.Pow: ast.Mult,
        ast.FloorDiv: ast.Div, ast.Mod: ast.Mult}
_CMP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
        ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is, ast.In: ast.NotIn, ast.NotIn: ast.In}
_BOOL = {ast.And: ast.Or, ast.Or: ast.And}


def _skip_ids(tree: ast.AST) -> set[int]:
    """ids of nodes never mutated: docstrings, f-strings, annotations, __all__."""
    skip: set[int] = set()

    def mark(node):
        for n in ast.walk(node):
            skip.add(id(n))

    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                mark(body[0])
        if isinstance(node, ast.JoinedStr):
            mark(node)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            if node.returns is not None:
                mark(node.returns)
            for a in node.args.args + node.args.kwonlyargs + node.args.posonlyargs:
                if a.annotation is not None:
                    mark(a.annotation)
        if isinstance(node, ast.AnnAssign):
            mark(node.annotation)
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            mark(node)
    return skip


def _sites(tree: ast.AST):
    """Every (node, description, apply) where apply(node) mutates that node in place."""
    skip = _skip_ids(tree)
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.BinOp) and type(node.op) in _BIN:
            new = _BIN[type(node.op)]
            out.append((node, f"{type(node.op).__name__} -> {new.__name__}", lambda n, new=new: setattr(n, "op", new())))
        elif isinstance(node, ast.AugAssign) and type(node.op) in _BIN:
            new = _BIN[type(node.op)]
            out.append((node, f"{type(node.op).__name__}= -> {new.__name__}=",
                        lambda n, new=new: setattr(n, "op", new())))
        elif isinstance(node, ast.Compare):
            for k, op in enumerate(node.ops):
                if type(op) in _CMP:
                    new = _CMP[type(op)]

                    def apply(n, k=k, new=new):
                        n.ops[k] = new()
                    out.append((node, f"{type(op).__name__} -> {new.__name__}", apply))
        elif isinstance(node, ast.BoolOp):
            new = _BOOL[type(node.op)]
            out.append((node, f"{type(node.op).__name__} -> {new.__name__}", lambda n, new=new: setattr(n, "op", new())))
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.Not)):
            out.append((node, f"{type(node.op).__name__} removed", lambda n: setattr(n, "op", ast.UAdd())
                        if isinstance(n.op, ast.USub) else setattr(n, "op", _Identity())))
        elif isinstance(node, ast.Constant) and type(node.value) in (bool, int, float):
            v = node.value
            if isinstance(v, bool):
                out.append((node, f"{v} -> {not v}", lambda n: setattr(n, "value", not n.value)))
            elif isinstance(v, int):
                out.append((node, f"{v} -> {v + 1}", lambda n: setattr(n, "value", n.value + 1)))
            else:
                out.append((node, f"{v!r} -> {2 * v if v else 1.0!r}",
                            lambda n: setattr(n, "value", 2 * n.value if n.value else 1.0)))
    return out


class _Identity(ast.UAdd):
    """``not x`` -> ``x``: rendered by _Unparser as nothing."""


def _unparse(tree: ast.AST) -> str:
    class Strip(ast.NodeTransformer):
        def visit_UnaryOp(self, node):
            self.generic_visit(node)
            return node.operand if isinstance(node.op, _Identity) else node

    return ast.unparse(ast.fix_missing_locations(Strip().visit(tree)))


def mutants_of(module: str) -> list[tuple[Mutant, str]]:
    src = (ROOT / module).read_text()
    lines = src.splitlines()
    n_sites = len(_sites(ast.parse(src)))
    out = []
    for i in range(n_sites):
        tree = ast.parse(src)           # a fresh tree per mutant: exactly one change each
        node, desc, apply = _sites(tree)[i]
        line, col = getattr(node, "lineno", 0), getattr(node, "col_offset", 0)
        apply(node)
        out.append((Mutant(module, i, line, col, desc, lines[line - 1].strip() if line else ""), _unparse(tree)))
    return out


# ---- running -----------------------------------------------------------------------------------
def _copy_tree(dst: Path) -> None:
    ignore = shutil.ignore_patterns(".git", "results", "__pycache__", ".pytest_cache", "*.egg-info", ".ci-venv")
    shutil.copytree(ROOT, dst, ignore=ignore, dirs_exist_ok=True)
    (dst / "results").mkdir(exist_ok=True)


def _pytest(copy_root: Path, args: list[str], timeout: float) -> tuple[str, float]:
    env = dict(os.environ, PYTHONPATH=str(copy_root), MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1")
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-p", "no:randomly", *args]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=copy_root, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        code = proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # pytest and any worker it forked (its own session)
        proc.wait()
        return "timeout", time.perf_counter() - t0
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
    dt = time.perf_counter() - t0
    if code == 0:
        return "survived", dt
    if code == 1:
        return "killed", dt
    # 2: interrupted / collection error (a mutant that breaks the import counts as killed), 5: none ran
    return ("killed" if code == 2 else "error"), dt


def run_module(module: str, copy_root: Path, max_mutants: int | None, log) -> list[Mutant]:
    tests = TESTS.get(module, DEFAULT_TESTS)
    status, base = _pytest(copy_root, tests, timeout=1800)
    if status != "survived":
        raise SystemExit(f"{module}: the unmutated test subset does not pass ({status}); fix that first")
    timeout = 3 * base + 10
    log(f"{module}: tests {' '.join(tests)} pass unmutated in {base:.1f} s; timeout {timeout:.0f} s")
    target = copy_root / module
    original = target.read_text()
    done = []
    try:
        for m, text in mutants_of(module)[:max_mutants]:
            target.write_text(text)
            m.status, m.seconds = _pytest(copy_root, tests, timeout)
            done.append(m)
            log(f"  #{m.index:3d} line {m.line:4d} {m.op:22s} {m.status:8s} {m.seconds:5.1f} s  {m.original[:60]}")
    finally:
        target.write_text(original)
    return done


# ---- report ------------------------------------------------------------------------------------
def render(results: list[dict], partial_note: str) -> str:
    by_mod: dict[str, list[dict]] = {}
    for r in results:
        by_mod.setdefault(r["module"], []).append(r)
    lines = ["# Mutation testing of the numerical core", "",
             "Generated by `python benchmarks/mutation.py` (self-contained AST runner: one mutation at a time on a "
             "copy of the repository, the module's test subset with `pytest -x`; operators in the script's "
             "docstring). Score = killed / (killed + survived + timed out); a timeout counts as not killed.", ""]
    if partial_note:
        lines += [f"**Partial:** {partial_note}", ""]
    lines += ["| module | tests | mutants | killed | survived | timed out | errors | score |",
              "|---|---|---:|---:|---:|---:|---:|---:|"]
    tot = dict(n=0, k=0, s=0, t=0, e=0)
    for mod, rs in by_mod.items():
        k = sum(r["status"] == "killed" for r in rs)
        s = sum(r["status"] == "survived" for r in rs)
        t = sum(r["status"] == "timeout" for r in rs)
        e = sum(r["status"] == "error" for r in rs)
        denom = k + s + t
        tests = " ".join(a for a in TESTS.get(mod, DEFAULT_TESTS) if a.startswith("tests/"))
        lines.append(f"| `{mod}` | {tests} | {len(rs)} | {k} | {s} | {t} | {e} | "
                     f"{100 * k / denom:.1f} % |" if denom else f"| `{mod}` | {tests} | {len(rs)} | 0 | 0 | 0 | {e} | - |")
        for key, v in zip("nkste", (len(rs), k, s, t, e)):
            tot[key] += v
    d = tot["k"] + tot["s"] + tot["t"]
    if len(by_mod) > 1 and d:
        lines.append(f"| **all** | | {tot['n']} | {tot['k']} | {tot['s']} | {tot['t']} | {tot['e']} | "
                     f"{100 * tot['k'] / d:.1f} % |")
    lines += ["", "## Surviving mutants", ""]
    surv = [r for r in results if r["status"] in ("survived", "timeout")]
    if not surv:
        lines.append("None.")
    else:
        lines += ["| module | line:col | mutation | source line | status | reason |", "|---|---:|---|---|---|---|"]
        for r in surv:
            reason = REASONS.get((r["module"], r["line"], r["col"], r["op"]), "not yet killed")
            src = r["original"].replace("|", "\\|")
            lines.append(f"| `{r['module']}` | {r['line']}:{r['col']} | {r['op']} | `{src[:90]}` | {r['status']} | {reason} |")
    return "\n".join(lines) + "\n"


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("modules", nargs="*", help="modules to mutate (default: all of MODULES)")
    ap.add_argument("--max-mutants", type=int, default=None, help="first N mutants per module (a smoke run)")
    ap.add_argument("--report-only", action="store_true", help="re-render results/mutation.md from mutation.json")
    ap.add_argument("--partial", default="", help="note printed at the top of the report")
    args = ap.parse_args(argv)
    if args.report_only:
        data = json.loads(OUT_JSON.read_text())
        OUT_MD.write_text(render(data["mutants"], args.partial or data.get("partial", "")))
        return 0
    # SIGTERM unwinds like Ctrl-C: the running pytest is killed and the temporary copy removed
    signal.signal(signal.SIGTERM, _interrupt)
    modules = args.modules or MODULES
    results = []
    if OUT_JSON.exists():  # keep other modules' earlier results; replace the ones run now
        results = [r for r in json.loads(OUT_JSON.read_text())["mutants"] if r["module"] not in modules]
    with tempfile.TemporaryDirectory(prefix="mutation-") as tmp:
        root = Path(tmp) / "repo"
        _copy_tree(root)
        for mod in modules:
            results += [asdict(m) for m in run_module(mod, root, args.max_mutants, lambda s: print(s, flush=True))]
            covered = sorted({r["module"] for r in results})
            partial = args.partial or (f"modules covered: {', '.join(covered)}; not yet run: "
                                       f"{', '.join(m for m in MODULES if m not in covered) or 'none'}")
            OUT_JSON.write_text(json.dumps({"partial": partial, "mutants": results}, indent=1) + "\n")
            OUT_MD.write_text(render(results, partial))
    print(f"wrote {OUT_MD.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
