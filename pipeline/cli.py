"""Command line: ``pipeline run FILE... [--out DIR] [--verbose]`` and ``pipeline list``.

Exit status: 0 success; 2 invalid input (nothing written); 3 a stage failed (its report is
written and shows the failure), or with --strict ended with a warning; 1 an internal error.
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_STAGE = 0, 1, 2, 3
PROBLEMS_DIR = Path(__file__).resolve().parent.parent / "problems"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pipeline", description="Optimal-trajectory and tracking-control pipeline "
                                "for robot manipulators (the chapter's examples and exercises).")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    r = sub.add_parser("run", help="run problem files and write their reports",
                       description="Validate every file first, then run each one's stages and write "
                                   "OUT/<problem>/{summary.json, report.md, report.html, *.svg}.")
    r.add_argument("files", nargs="+", type=Path, metavar="FILE", help="problem YAML file(s)")
    r.add_argument("--out", type=Path, default=Path("results"), metavar="DIR",
                   help="output folder (default: results/)")
    r.add_argument("--config", type=Path, default=None, metavar="YAML",
                   help="numerical settings (default: configs/default.yaml)")
    r.add_argument("--no-index", action="store_true", help="do not rewrite OUT/index.{md,html}")
    r.add_argument("--verbose", "-v", action="store_true", help="show tracebacks and solver detail")
    r.add_argument("--strict", action="store_true", help="exit 3 also when a stage ends with a warning "
                                                          "(e.g. a failed maximum-principle check)")
    r.add_argument("--quiet", "-q", action="store_true", help="print only errors")
    ls = sub.add_parser("list", help="list the shipped problems and their titles",
                        description="List problems/*.yaml with their titles.")
    ls.add_argument("--dir", type=Path, default=PROBLEMS_DIR, help="folder of problem files")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "list":
            return _list(args)
        return _run(args)
    except KeyboardInterrupt:
        print("interrupted; nothing half-written was left behind", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not bad input: short line unless --verbose
        if getattr(args, "verbose", False):
            traceback.print_exc()
        else:
            print(f"internal error: {type(exc).__name__}: {exc} (rerun with --verbose for the traceback)",
                  file=sys.stderr)
        return EXIT_INTERNAL


def _list(args) -> int:
    from pipeline.problem import read_yaml

    for f in sorted(Path(args.dir).glob("*.yaml")):
        try:
            data, _ = read_yaml(f)
            title = data.get("title", "") if isinstance(data, dict) else ""
        except Exception:  # listing must not die on one bad file
            title = "(unreadable)"
        print(f"{f.stem:<14} {title}")
    return EXIT_OK


def _run(args) -> int:
    from pipeline.errors import InputError
    from pipeline.problem import load_problem

    say = (lambda *a, **k: None) if args.quiet else (lambda *a, **k: print(*a, **k, flush=True))
    loaded, faults = [], []
    for f in args.files:  # validate everything before running anything
        try:
            loaded.append(load_problem(f, args.config))
        except InputError as exc:
            faults.extend(exc.lines())
            if args.verbose:
                traceback.print_exc()
    if faults:
        for line in faults:
            print(line, file=sys.stderr)
        return EXIT_INPUT

    from pipeline.runner import run_problem, write_results

    status = EXIT_OK
    written = []
    tic = time.perf_counter()
    for k, prob in enumerate(loaded, 1):
        say(f"[{k}/{len(loaded)}] {prob.id}: {prob.spec.title}")
        run = run_problem(prob, progress=lambda stage, line: say(f"    {stage:<9} {line}"), defer=True)
        folder = write_results(run, args.out)
        written.append((prob, run))
        say(f"    report    {folder / 'report.html'} ({run.wall_time:.2f} s)")
        for name, r in run.results.items():
            if r.status == "failed" or (r.status == "warning" and args.strict):
                status = EXIT_STAGE
            if r.status != "ok":
                print(f"{prob.path}: stages.{name}: {r.status}: {r.message}", file=sys.stderr)
                if args.verbose and "traceback" in r.extras:
                    print(r.extras["traceback"], file=sys.stderr)
    if not args.no_index:
        from pipeline.index import update_index

        update_index(args.out)
    say(f"done: {len(loaded)} problem(s) in {time.perf_counter() - tic:.2f} s")
    return status
