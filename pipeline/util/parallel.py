"""Run independent pieces of work on several cores by forking the current process.

A forked child inherits everything already built (CasADi functions, IPOPT solvers), so the
work can be split without pickling any solver: only the inputs' indices go in and the plain
results (dataclasses of numpy arrays) come back through a pipe. The parent takes a share of
the work itself. Where fork is unavailable, with one worker, or when a child fails, the
affected items are computed in the parent: the answer never depends on the number of workers,
only the wall time does. Two failures end the work instead: a child's exception whose class sets
``stops_run`` (a solve's wall-time guard, util.wall) is raised in the parent, and a child that
outlives ``timeout`` raises the caller's ``on_timeout()`` if one is given: a time limit may stop
a run, never let a recomputation or a lost item decide what it answers.
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import sys
import time
from typing import Callable, Sequence, TypeGuard

from pipeline.util import interrupt


def available_workers(requested: int | str) -> int:
    """``requested`` workers, or the usable cores for ``"auto"``; 1 where fork is missing."""
    if not hasattr(os, "fork"):
        return 1
    if requested == "auto":
        try:
            return max(len(os.sched_getaffinity(0)), 1)
        except AttributeError:  # not on Linux
            return max(os.cpu_count() or 1, 1)
    return max(int(requested), 1)


def _read_all(fd: int, deadline: float) -> bytes | None:
    chunks: list[bytes] = []
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        ready, _, _ = select.select([fd], [], [], left)
        if not ready:
            return None
        b = os.read(fd, 1 << 20)
        if not b:
            return b"".join(chunks)
        chunks.append(b)


def fork_map(fn: Callable, items: Sequence, workers: int, timeout: float = 600.0,
             idle: Callable[[dict], None] | None = None,
             on_timeout: Callable[[], BaseException] | None = None) -> list:
    """``[fn(x) for x in items]`` on ``workers`` processes that take the next item when free.

    ``fn`` must not write files; its results must pickle. If a child fails, the items it had taken
    are recomputed in the parent (an exception then surfaces there), unless its exception stops
    the run (``stops_run``): it is raised here. A child that times out is killed; then
    ``on_timeout()`` is raised if given, else its items are recomputed in the parent.
    ``idle(done)``, if given, runs in the parent once no item is left to take, while the children
    finish theirs (serially: after the last item); ``done`` maps the index of every item the
    parent computed to its result. It may start work that will probably be needed next."""
    items = list(items)
    workers = min(workers, len(items))
    if workers <= 1 or not hasattr(os, "fork"):
        out = []
        for x in items:
            out.append(fn(x))
            interrupt.check()
        if idle:
            idle(dict(enumerate(out)))
        return out
    import multiprocessing

    counter = multiprocessing.get_context("fork").Value("i", 0)  # next item, shared and locked

    def take() -> int:
        with counter.get_lock():
            i = counter.value
            counter.value += 1
        return i

    def work() -> dict:
        done = {}
        while (i := take()) < len(items):
            done[i] = fn(items[i])
            interrupt.check()
        return done

    children = [Forked(work, timeout=timeout) for _ in range(workers - 1)]
    try:
        results = work()
        if idle:
            idle(dict(results))
    except BaseException:  # interrupted or failed here: stop the children instead of waiting for them
        for child in children:
            child.cancel()
        raise
    finally:  # whatever happens here, no child is left behind
        collected = [child.collect() for child in children]
    for child, (ok, res) in zip(children, collected):
        if _stops_run(res):
            raise res
        if child.timed_out and on_timeout is not None:
            raise on_timeout()
        if ok and isinstance(res, dict):  # a child's value is its work(): index -> result
            results.update(res)
    interrupt.check()
    return [results[i] if i in results else fn(items[i]) for i in range(len(items))]


def _stops_run(value: object) -> TypeGuard[BaseException]:
    """Whether a child's failure is an exception that ends the run (its class sets ``stops_run``)."""
    return isinstance(value, BaseException) and bool(getattr(value, "stops_run", False))


def _failure(exc: BaseException) -> bytes:
    """A child's failure for the parent: the exception itself if it stops the run (and pickles),
    else its repr (the parent recomputes)."""
    if _stops_run(exc):
        try:
            return pickle.dumps(("stop", exc), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:  # noqa: BLE001 - an unpicklable exception: the parent recomputes
            pass
    return pickle.dumps(("error", repr(exc)))


class Forked:
    """``fn()`` computed in a forked child while the parent goes on; :meth:`result` collects it.

    Without fork (or with ``enabled`` False) ``fn`` runs in the parent when the result is asked
    for; if the child dies, times out or its result does not pickle, likewise. Either way the
    value is the one ``fn()`` returns. A child's exception whose class sets ``stops_run`` is
    raised by :meth:`result` instead (computing it again would end the same way, later)."""

    def __init__(self, fn: Callable, enabled: bool = True, timeout: float = 600.0):
        self.fn, self.timeout = fn, timeout
        self.timed_out = False
        self.pid: int | None = None  # the child's process id and the read end of its pipe, while it runs
        self.fd: int | None = None
        if not (enabled and hasattr(os, "fork")):
            return
        sys.stdout.flush()
        sys.stderr.flush()
        r, w = os.pipe()
        # SIGINT / SIGTERM held across the fork: the interrupt handler's exception raised inside a
        # fork hook is printed as "Exception ignored" with a traceback and lost (measured: SIGTERM in
        # logging's _releaseLock); held, it is delivered right after, in the parent's code below
        held = signal.pthread_sigmask(signal.SIG_BLOCK, (signal.SIGINT, signal.SIGTERM))
        pid = os.fork()
        if pid == 0:
            os.close(r)
            try:
                signal.pthread_sigmask(signal.SIG_SETMASK, held)  # inside the try: never back into the parent's code
                value = fn()
                interrupt.check()  # a signal swallowed by a solver in the child: not a result
                payload = pickle.dumps(("ok", value), protocol=pickle.HIGHEST_PROTOCOL)
            except BaseException as exc:  # noqa: BLE001 - the parent recomputes (an interrupted child too:
                payload = _failure(exc)  # its partial work is never an answer), or re-raises (stops_run)
            try:
                with os.fdopen(w, "wb") as f:
                    f.write(payload)
            finally:
                os._exit(0)
        os.close(w)
        self.pid, self.fd = pid, r
        try:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)  # a held signal's handler raises here
        except BaseException:
            self.cancel()  # known to no caller yet: stop it here
            raise

    def cancel(self) -> None:
        """Stop the child (SIGKILL) and reap it; its result is then never used. Idempotent."""
        pid, fd = self.pid, self.fd
        if pid is None or fd is None:
            return
        try:
            os.kill(pid, 9)
        except ProcessLookupError:
            pass
        os.close(fd)
        os.waitpid(pid, 0)
        self.pid = self.fd = None

    def collect(self) -> tuple[bool, object]:
        """(True, the child's value), or (False, None) if it failed, timed out or never ran, or
        (False, the exception) if its exception stops the run (``stops_run``)."""
        pid, fd = self.pid, self.fd
        if pid is None or fd is None:
            return False, None
        data = _read_all(fd, time.monotonic() + self.timeout)
        os.close(fd)
        if data is None:  # timed out: stop it
            self.timed_out = True
            try:
                os.kill(pid, 9)
            except ProcessLookupError:
                pass
        os.waitpid(pid, 0)
        self.pid = self.fd = None
        status, value = pickle.loads(data) if data else ("error", "no result")
        if status == "stop":
            return False, value
        return status == "ok", value if status == "ok" else None

    def result(self):
        ok, value = self.collect()
        interrupt.check()
        if _stops_run(value):
            raise value
        if ok:
            return value
        value = self.fn()
        interrupt.check()
        return value
