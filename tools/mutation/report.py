"""Read mutmut's results (./mutants/*.meta) and write results/mutation.md.

A survivor counts as *equivalent* (no input can observe it) or *unobservable* (a tolerance or tie
rule changed by a small factor) only when its reason is recorded, either as a trailing comment on
the mutated line of the source::

    x = a <= b  # mutmut: equivalent: a == b is the tie, where both branches agree

(optionally narrowed to the changes it excuses, alternatives separated by '|', several reasons on a
line by '; ': ``# mutmut: unobservable(> -> >=): why; mutmut: equivalent(0.0 -> | 1.0 -> 2.0): why``), or
in tools/mutation/reasons.toml, keyed by module, function and the mutation (text before -> after),
which survive edits elsewhere in the file. Everything else that is not killed or timed out --
survived, no tests, not run, suspicious -- counts as survived. See tools/mutation/README.md.

Usage: ``python tools/mutation/report.py [--mutants mutants] [--out results/mutation.md]``
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

ROOT = Path(__file__).resolve().parents[2]
KINDS = ("equivalent", "unobservable")
# mutmut's exit codes (mutmut/stats.py): 1 a test failed, 3 pytest's internal error; the SIGXCPU
# family and 36 are its timeout; -9 is the SIGKILL that follows an ignored SIGXCPU
KILLED = {1, 3, 37}
TIMED_OUT = {36, 24, -24, 152, 255, -9}
_COMMENT = re.compile(r"mutmut:\s*(equivalent|unobservable)(?:\((?P<sel>.*?)\))?:\s+(?P<why>.+?)(?=\s*;\s*mutmut:|$)")


@dataclass(frozen=True)
class Mutant:
    """One mutant: its key, mutmut's exit code and the change it makes."""

    key: str
    module: str
    function: str
    exit_code: int | None
    line: int
    before: str
    after: str
    seconds: float = 0.0


@dataclass(frozen=True)
class Reason:
    """Why a surviving mutant cannot (or need not) be observed."""

    kind: str
    why: str
    where: str


@dataclass
class ModuleTally:
    """The counts of one module (and the sum of its mutants' test time, in seconds)."""

    path: str
    mutants: int = 0
    killed: int = 0
    timed_out: int = 0
    survived: int = 0
    equivalent: int = 0
    unobservable: int = 0
    seconds: float = 0.0
    excused: list[tuple[Mutant, Reason]] = field(default_factory=list)
    survivors: list[Mutant] = field(default_factory=list)

    @property
    def score(self) -> float:
        """(killed + timed out) / (mutants - equivalent - unobservable), in [0, 1]."""
        scored = self.mutants - self.equivalent - self.unobservable
        return (self.killed + self.timed_out) / scored if scored else 1.0

    @property
    def excused_share(self) -> float:
        """(equivalent + unobservable) / mutants."""
        return (self.equivalent + self.unobservable) / self.mutants if self.mutants else 0.0


def function_name(key: str) -> str:
    """``pipeline.m.xǁCǁf__mutmut_3`` -> ``C.f``; ``pipeline.m.x_f__mutmut_3`` -> ``f``."""
    local = key.rpartition(".")[2].partition("__mutmut_")[0]
    if "ǁ" in local:
        _, cls, name = local.split("ǁ")
        return f"{cls}.{name}"
    return local[2:] if local.startswith("x_") else local


def _span_text(lines: list[str], span: list[int]) -> str:
    """The source text of a libcst span [line, col, end line, end col] (lines 1-based, end exclusive)."""
    l0, c0, l1, c1 = span
    if l0 == l1:
        return lines[l0 - 1][c0:c1]
    return "\n".join([lines[l0 - 1][c0:], *lines[l0:l1 - 1], lines[l1 - 1][:c1]])


def replacement(orig: str, mutant: str) -> tuple[str, str]:
    """The smallest (before, after) pair of text that turns ``orig`` into ``mutant``."""
    p = 0
    while p < min(len(orig), len(mutant)) and orig[p] == mutant[p]:
        p += 1
    s = 0
    while s < min(len(orig), len(mutant)) - p and orig[-1 - s] == mutant[-1 - s]:
        s += 1
    return orig[p:len(orig) - s], mutant[p:len(mutant) - s]


def _widen(orig: str, mutant: str, before: str) -> str:
    """The mutant's text for the whole span ``before`` (the replacement diff can be narrower)."""
    i = orig.find(before)
    while i >= 0:
        tail = len(orig) - i - len(before)
        if mutant.startswith(orig[:i]) and (tail == 0 or mutant.endswith(orig[-tail:])):
            return mutant[i:len(mutant) - tail]
        i = orig.find(before, i + 1)
    return replacement(orig, mutant)[1]


def load_mutants(mutants_dir: Path, path: str, source: str) -> list[Mutant]:
    """The mutants mutmut recorded for the module at ``path`` (relative to the project root)."""
    meta = json.loads((mutants_dir / f"{path}.meta").read_text(encoding="utf-8"))
    spans = json.loads((mutants_dir / f"{path}.spans").read_text(encoding="utf-8"))["spans"]
    mutated = (mutants_dir / path).read_text(encoding="utf-8").splitlines()
    lines = source.splitlines()
    module = path.removesuffix(".py").replace("/", ".")
    out = []
    for key, code in meta["exit_code_by_key"].items():
        local = key.rpartition(".")[2]
        stem = local.partition("__mutmut_")[0]
        orig_fn, mut_fn = ("\n".join(mutated[a - 1:b]) for a, b in (spans[f"{stem}__mutmut_orig"], spans[local]))
        mut_fn = mut_fn.replace(local, f"{stem}__mutmut_orig", 1)
        span = meta.get("source_span_by_key", {}).get(key)
        before = _span_text(lines, span) if span else replacement(orig_fn, mut_fn)[0]
        after = _widen(orig_fn, mut_fn, before) if span else replacement(orig_fn, mut_fn)[1]
        out.append(Mutant(key, module, function_name(key), code, span[0] if span else 0, before, after,
                          meta.get("durations_by_key", {}).get(key, 0.0)))
    return out


def inline_reasons(source: str) -> dict[int, list[tuple[str, str | None, str]]]:
    """``{line: [(kind, selector or None, why)]}`` from ``# mutmut: kind[(before -> after)]: why`` comments.

    A comment-only line applies to the next code line (for a line too long to carry it).
    """
    found: dict[int, list[tuple[str, str | None, str]]] = {}
    pending: list[tuple[str, str | None, str]] = []  # from comment-only lines, for the next code line
    for number, text in enumerate(source.splitlines(), start=1):
        comment = text[text.find("#"):] if "#" in text else ""  # a '#' inside a string is rare here
        here = [(m.group(1), m.group("sel"), m.group("why").strip()) for m in _COMMENT.finditer(comment)]
        if text.strip().startswith("#"):
            pending += here
            continue
        if here or pending:
            found[number] = pending + here
        pending = []
    return found


def load_toml_reasons(path: Path) -> list[dict]:
    """The ``[[mutant]]`` entries of reasons.toml (module, function, before, after, kind, why[, nth])."""
    if not path.exists():
        return []
    entries = tomllib.loads(path.read_text(encoding="utf-8")).get("mutant", [])
    for e in entries:
        missing = {"module", "function", "before", "after", "kind", "why"} - set(e)
        if missing or e["kind"] not in KINDS:
            raise ValueError(f"{path}: entry {e} lacks {sorted(missing)} or has a kind not in {KINDS}")
    return entries


def _same_change(m: Mutant, before: str, after: str) -> bool:
    """Whether the mutant replaces ``before`` by ``after``: the whole mutated span, or a part of it."""
    squash = lambda s: re.sub(r"\s+", " ", s.strip())
    mb, ma, b, a = squash(m.before), squash(m.after), squash(before), squash(after)
    if (mb, ma) == (b, a):
        return True
    i = mb.find(b) if b else -1
    while i >= 0:
        if mb[:i] + a + mb[i + len(b):] == ma:
            return True
        i = mb.find(b, i + 1)
    return False


def find_reasons(mutants: list[Mutant], source: str, entries: list[dict]) -> tuple[dict[str, Reason], list[dict]]:
    """Reasons for the mutants that have one (inline comment first, then reasons.toml), and the unused entries."""
    reasons: dict[str, Reason] = {}
    inline = inline_reasons(source)
    for m in mutants:
        for kind, sel, why in inline.get(m.line, []):
            if sel is None or any(_same_change(m, *(part.strip() for part in alt.split("->", 1))) for alt in sel.split("|")):
                reasons[m.key] = Reason(kind, why, f"comment on line {m.line}")
                break
    unused = []
    for e in entries:
        hits = sorted((m for m in mutants if m.module == e["module"] and m.function == e["function"]
                       and _same_change(m, e["before"], e["after"])), key=lambda m: m.line)
        if "nth" in e:
            hits = hits[e["nth"] - 1:e["nth"]]
        for m in hits:
            reasons.setdefault(m.key, Reason(e["kind"], e["why"], "tools/mutation/reasons.toml"))
        if not hits:
            unused.append(e)
    return reasons, unused


def tally(path: str, mutants: list[Mutant], reasons: dict[str, Reason]) -> ModuleTally:
    """Count one module: killed, timed out; a survivor is excused only by its reason."""
    t = ModuleTally(path)
    for m in mutants:
        t.mutants += 1
        t.seconds += m.seconds
        if m.exit_code in KILLED:
            t.killed += 1
        elif m.exit_code in TIMED_OUT:
            t.timed_out += 1
        elif m.key in reasons and m.exit_code == 0:
            r = reasons[m.key]
            t.equivalent += r.kind == "equivalent"
            t.unobservable += r.kind == "unobservable"
            t.excused.append((m, r))
        else:  # survived, no tests (33), not run (None), suspicious ...
            t.survived += 1
            t.survivors.append(m)
    return t


_STATUS = {0: "survived", 33: "no tests", 5: "no tests", None: "not run"}


def _short(text: str, width: int = 60) -> str:
    text = re.sub(r"\s+", " ", text.strip()).replace("|", "\\|")
    return f"`{text[:width]}{'…' if len(text) > width else ''}`" if text else "(nothing)"


def render(tallies: list[ModuleTally], unmeasured: list[str], unused: list[dict], machine: str) -> str:
    """results/mutation.md from the module tallies."""
    head = ["# Mutation testing (mutmut)", "",
            "Generated by `python tools/mutation/report.py` from mutmut's results in ./mutants/ "
            "(how to run: tools/mutation/README.md). Every mutant was run, those with a recorded reason too.", "",
            "score = (killed + timed out) / (mutants - equivalent - unobservable); a mutant that survived, "
            "had no covering test or was not run counts as survived. *equivalent*: no input can observe it; "
            "*unobservable*: a tolerance or tie rule changed by a small factor (reason stated below).", "",
            f"Machine: {machine}", "",
            "| module | mutants | killed | timed out | survived | equivalent | unobservable | score |",
            "|---|---:|---:|---:|---:|---:|---:|---:|"]
    # no test times here: committed results carry no wall times (main() prints them instead)
    rows = [f"| {t.path} | {t.mutants} | {t.killed} | {t.timed_out} | {t.survived} | {t.equivalent} | "
            f"{t.unobservable} | {100 * t.score:.1f} % |" for t in tallies]
    body = ["", "Tests: the unit test files named by `python_files` in the `[tool.mutmut]` section of pyproject.toml.",
            "", "Not yet measured with mutmut (no score is claimed for these modules; the home-grown runner's older "
            f"numbers are gone with it): {', '.join(unmeasured) if unmeasured else 'none'}.", "",
            "## Survivors", ""]
    survivors = [f"- {t.path} `{m.function}` line {m.line} ({_STATUS.get(m.exit_code, 'suspicious')}): "
                 f"{_short(m.before)} -> {_short(m.after)}" for t in tallies for m in t.survivors]
    body += survivors or ["none"]
    body += ["", "## Equivalent and unobservable mutants", ""]
    body += [f"- {t.path} `{m.function}` line {m.line}: {_short(m.before)} -> {_short(m.after)} -- "
             f"**{r.kind}** ({r.where}): {r.why}" for t in tallies for m, r in t.excused] or ["none"]
    if unused:
        body += ["", "## Recorded reasons that match no surviving mutant (stale?)", ""]
        body += [f"- {e['module']} `{e['function']}`: {_short(e['before'])} -> {_short(e['after'])}" for e in unused]
    return "\n".join(head + rows + body) + "\n"


def measured_modules(pyproject: Path) -> list[str]:
    """The modules named by ``only_mutate`` in the ``[tool.mutmut]`` section."""
    return list(tomllib.loads(pyproject.read_text(encoding="utf-8"))["tool"]["mutmut"]["only_mutate"])


def build(root: Path, mutants_dir: Path, reasons_path: Path, machine: str) -> tuple[str, list[ModuleTally]]:
    """The report text and the tallies, for the project at ``root``."""
    entries = load_toml_reasons(reasons_path)
    paths = measured_modules(root / "pyproject.toml")
    modules = {path.removesuffix(".py").replace("/", ".") for path in paths}
    tallies, unused = [], [e for e in entries if e["module"] not in modules]
    for path in paths:
        source = (root / path).read_text(encoding="utf-8")
        mutants = load_mutants(mutants_dir, path, source)
        module = path.removesuffix(".py").replace("/", ".")
        reasons, stale = find_reasons(mutants, source, [e for e in entries if e["module"] == module])
        tallies.append(tally(path, mutants, reasons))
        unused += stale
    done = {t.path for t in tallies}
    unmeasured = sorted(str(p.relative_to(root)) for p in (root / "pipeline").rglob("*.py")
                        if p.name != "__init__.py" and str(p.relative_to(root)) not in done)
    return render(tallies, unmeasured, unused, machine), tallies


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=ROOT)
    ap.add_argument("--mutants", type=Path, default=None, help="mutmut's folder (default ROOT/mutants)")
    ap.add_argument("--reasons", type=Path, default=None, help="default ROOT/tools/mutation/reasons.toml")
    ap.add_argument("--out", type=Path, default=None, help="default ROOT/results/mutation.md")
    ap.add_argument("--machine", default="2 cores shared with other work (loaded), mutmut 3.10, 1 worker, nice 15")
    a = ap.parse_args(argv)
    text, tallies = build(a.root, a.mutants or a.root / "mutants", a.reasons or a.root / "tools/mutation/reasons.toml",
                          a.machine)
    out = a.out or a.root / "results/mutation.md"
    out.write_text(text, encoding="utf-8")
    for t in tallies:
        print(f"{t.path}: {t.mutants} mutants, score {100 * t.score:.1f} %, excused {100 * t.excused_share:.0f} %, "
              f"{t.seconds:.0f} s of test time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
