"""Command line: ``pipeline run PROBLEM... [--out DIR]``, ``pipeline sweep PROBLEM``, ``pipeline list``,
``pipeline --version``.

PROBLEM is a file path or the name of a shipped problem (``pipeline list`` shows them).
Exit status: 0 success; 2 invalid input (nothing written); 3 a stage failed (its report is
written and shows the failure), or with --strict ended with a warning; 1 an internal error;
130 / 143 interrupted by SIGINT / SIGTERM (nothing half-written is left behind).
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from pipeline.util import interrupt, quiet

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_STAGE = 0, 1, 2, 3
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")


def clean(text: Any, limit: int = 2000) -> str:
    """Text safe for a terminal: control characters (escape sequences, bidi overrides) shown as
    '?', and at most ``limit`` characters."""
    s = str(text)
    s = s if len(s) <= limit else s[: limit - 3] + "..."
    return _CONTROL.sub("?", s)


def _version() -> str:
    from pipeline.util.version import __version__

    return f"pipeline {__version__}"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pipeline", description="Optimal-trajectory and tracking-control pipeline "
                                "for robot manipulators (the chapter's examples and exercises, and real arms).")
    p.add_argument("--version", action="version", version=_version())
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    r = sub.add_parser("run", help="run problems and write their reports",
                       description="Validate every problem first, then run each one's stages and write "
                                   "OUT/<problem>/{summary.json, report.md, report.html, *.svg, timing.json}.")
    r.add_argument("files", nargs="+", metavar="PROBLEM",
                   help="a problem YAML file, or the name of a shipped problem (see `pipeline list`)")
    r.add_argument("--out", type=Path, default=Path("results"), metavar="DIR",
                   help="output folder (default: results/)")
    r.add_argument("--config", type=Path, default=None, metavar="YAML",
                   help="numerical settings (default: the shipped configs/default.yaml)")
    r.add_argument("--no-index", action="store_true", help="do not rewrite OUT/index.{md,html}")
    r.add_argument("--verbose", "-v", action="store_true", help="show tracebacks and solver detail")
    r.add_argument("--strict", action="store_true", help="exit 3 also when a stage ends with a warning "
                                                          "(e.g. a failed maximum-principle check)")
    r.add_argument("--quiet", "-q", action="store_true", help="print only errors")
    sw = sub.add_parser("sweep", help="Monte-Carlo over the plant parameters of a problem's sweep: section",
                        description="Compute the plan once, then replay and track it on sampled plants; write "
                                    "OUT/<problem>/sweep/{samples.csv, summary.json, report.md, report.html, "
                                    "worst_<k>.yaml, timing.json}.")
    sw.add_argument("file", metavar="PROBLEM", help="a problem YAML file with a sweep: section, or a shipped name")
    sw.add_argument("--samples", type=int, default=None, metavar="N", help="override sweep.samples")
    sw.add_argument("--seed", type=int, default=None, metavar="S", help="override sweep.seed")
    sw.add_argument("--out", type=Path, default=Path("results"), metavar="DIR", help="output folder (default: results/)")
    sw.add_argument("--workers", type=int, default=None, metavar="K",
                    help="dask worker processes on 127.0.0.1 (default: usable cores; 1: in process, no dask)")
    sw.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="an existing dask scheduler (tcp://host:port or a scheduler file)")
    sw.add_argument("--quiet", "-q", action="store_true", help="no progress bar, print only errors")
    sw.add_argument("--verbose", "-v", action="store_true", help="show tracebacks")
    ls = sub.add_parser("list", help="list the shipped problems and their titles",
                        description="List the shipped problems (or the *.yaml files of --dir) with their titles.")
    ls.add_argument("--dir", type=Path, default=None, help="folder of problem files (default: the shipped ones)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    previous = interrupt.install()
    # --verbose asks for the solvers' own output too, for this call only (forked stage workers inherit it)
    quiet.set_solver_output(True if getattr(args, "verbose", False) else None)
    try:
        commands = {"list": _list, "sweep": _sweep, "run": _run}
        code = commands[args.command](args)
        sys.stdout.flush()  # a closed pipe shows here, inside the handlers, not at interpreter exit
        return code
    except BrokenPipeError:  # the reader went away (`pipeline list | head`): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        return EXIT_OK
    except KeyboardInterrupt:
        return main_interrupted(signal.SIGINT)
    except _Terminated:
        return main_interrupted(signal.SIGTERM)
    except Exception as exc:  # a bug, not bad input: short line unless --verbose
        sig = interrupt.pending()
        if sig is not None:  # the signal's exception came out wrapped (see _run): still an interruption
            return main_interrupted(sig)
        if getattr(args, "verbose", False):
            traceback.print_exc()
        else:
            print(clean(f"internal error: {type(exc).__name__}: {exc} (rerun with --verbose for the traceback)"),
                  file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        interrupt.restore(previous)
        quiet.set_solver_output(None)


_Terminated = interrupt.Terminated


def main_interrupted(signum: int) -> int:
    """The line and exit status (130 SIGINT, 143 SIGTERM) of an interrupted command."""
    if signum == signal.SIGTERM:
        print("terminated; nothing half-written was left behind", file=sys.stderr)
        return 143
    print("interrupted; nothing half-written was left behind", file=sys.stderr)
    return 130


def _list(args) -> int:
    from pipeline.spec.resources import shipped_problems
    from pipeline.spec.yaml_io import read_yaml

    found = ({f.stem: f for f in sorted(Path(args.dir).glob("*.yaml"))} if args.dir is not None
             else shipped_problems())
    for name, f in found.items():
        try:
            data, _ = read_yaml(f)
            title = data.get("title", "") if isinstance(data, dict) else ""
        except Exception:  # listing must not die on one bad file
            title = "(unreadable)"
        print(clean(f"{name:<14} {title if isinstance(title, str) else '(no title)'}", 160))
    return EXIT_OK


def _sweep(args) -> int:
    """``pipeline sweep``: exit 0 ok, 2 invalid input, 3 the plan failed or a sample failed."""
    from pipeline.loading import load_problem
    from pipeline.spec.faults import InputError, PipelineError
    from pipeline.sweep import sweep, write_sweep

    faults = [] if args.samples is None or args.samples >= 1 else ["--samples must be >= 1"]
    if args.workers is not None and args.workers < 1:
        faults.append("--workers must be >= 1")
    bad_out = _check_out(args.out)
    faults += [bad_out] if bad_out else []
    try:
        problem = load_problem(args.file)
        if problem.spec.sweep is None:
            faults.append(f"{problem.path}: sweep: the problem has no sweep section")
    except InputError as exc:
        faults += exc.lines()
    if faults:
        for line in faults:
            print(clean(line), file=sys.stderr)
        return EXIT_INPUT
    try:
        res = sweep(problem, samples=args.samples, seed=args.seed, workers=args.workers, scheduler=args.scheduler,
                    quiet=args.quiet)
    except PipelineError as exc:
        print(clean(f"{problem.path}: {exc}"), file=sys.stderr)
        return EXIT_STAGE
    folder = write_sweep(res, args.out)
    s = res.summary
    if not args.quiet:
        rate = "-" if s["success_rate"] is None else f"{s['success_rate']:.4f}"
        print(clean(f"{problem.id}: {s['rows']} row(s), {s['failed']} failed, success rate {rate}; "
                    f"{folder / 'report.html'} ({res.timing['samples_per_s']:.1f} samples/s)"), flush=True)
    return EXIT_STAGE if s["failed"] else EXIT_OK


def _load_all(args) -> tuple[list, list[str]]:
    """Every problem validated before anything runs: (problems, fault lines)."""
    from pipeline.loading import load_problem
    from pipeline.spec.faults import InputError

    loaded, faults = [], []
    for f in args.files:
        try:
            loaded.append(load_problem(f, args.config))
        except InputError as exc:
            faults.extend(exc.lines())
            if args.verbose:
                traceback.print_exc()
    seen: dict[str, str] = {}
    for p in loaded:  # one results folder per problem: two files of one stem would overwrite each other
        if p.id in seen:
            faults.append(f"{p.path}: writes results to '{p.id}/' like {seen[p.id]}; rename one of them "
                          "or run them with different --out folders")
        seen.setdefault(p.id, str(p.path))
    return loaded, faults


def _check_out(out: Path) -> str | None:
    """Why ``out`` cannot take results, or None (checked before any computing)."""
    import os

    if out.exists() and not out.is_dir():
        return f"{out}: --out is an existing file, not a folder"
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not os.access(probe, os.W_OK | os.X_OK):
        return f"{out}: --out is not writable (no write permission on {probe})"
    return None


def _check_previous(out: Path, problem_id: str) -> str | None:
    """Why ``out/<id>/`` must not be replaced: a file there, or a summary.json that is not a
    pipeline result of this problem (corrupt, or another tool's / problem's): never overwrite it."""
    import json

    folder = out / problem_id
    if folder.exists() and not folder.is_dir():
        return f"{folder}: exists and is not a results folder; remove it or choose another --out"
    summary = folder / "summary.json"
    if not summary.exists():
        return None
    try:
        data = json.loads(summary.read_text(encoding="utf-8")[:50_000_000])
    except (OSError, UnicodeDecodeError, ValueError):
        return f"{summary}: not a readable pipeline summary (corrupt?); remove it or choose another --out"
    if not isinstance(data, dict) or data.get("problem") != problem_id or "input_hash" not in data:
        return f"{summary}: holds results that are not this problem's ({problem_id}); remove it or choose another --out"
    return None


def _run(args) -> int:
    say = (lambda *a, **k: None) if args.quiet else (lambda *a, **k: print(*(clean(x) for x in a), **k, flush=True))
    loaded, faults = _load_all(args)
    bad_out = _check_out(args.out)
    if bad_out:
        faults.append(bad_out)
    else:
        faults += [m for m in (_check_previous(args.out, p.id) for p in loaded) if m]
    if faults:
        for line in faults:
            print(clean(line), file=sys.stderr)
        return EXIT_INPUT

    from pipeline.report.write import write_results
    from pipeline.runner import run_problem

    status = EXIT_OK
    tic = time.perf_counter()
    for k, prob in enumerate(loaded, 1):
        say(f"[{k}/{len(loaded)}] {prob.id}: {prob.spec.title}")
        try:
            result = run_problem(prob, progress=lambda stage, line: say(f"    {stage:<9} {line}"), defer=True,
                                 preload=("pipeline.report.figures",) if prob.config.report.figures else ())
            folder = write_results(result, args.out)
            interrupt.check()
        except (KeyboardInterrupt, _Terminated, BrokenPipeError):
            raise
        except Exception as exc:  # one problem's internal error does not abort the batch
            # a signal's exception raised inside an import or a class body comes out wrapped (measured:
            # SIGTERM during matplotlib's import as "RuntimeError: Error calling __set_name__"): the
            # signal, not the wrapper, decides
            interrupt.check()
            print(clean(f"{prob.path}: internal error: {type(exc).__name__}: {exc}"), file=sys.stderr)
            if args.verbose:
                traceback.print_exc()
            status = EXIT_INTERNAL
            continue
        say(f"    report    {folder / 'report.html'} ({result.wall_time:.2f} s)")
        for name, r in result.done.items():
            if r.status == "failed" or (r.status == "warning" and args.strict):
                status = max(status, EXIT_STAGE) if status != EXIT_INTERNAL else status
            if r.status != "ok":
                print(clean(f"{prob.path}: stages.{name}: {r.status}: {r.message}"), file=sys.stderr)
                if args.verbose and r.traceback:
                    print(r.traceback, file=sys.stderr)
    if not args.no_index:
        from pipeline.report.index import update_index

        update_index(args.out)
    say(f"done: {len(loaded)} problem(s) in {time.perf_counter() - tic:.2f} s")
    return status
