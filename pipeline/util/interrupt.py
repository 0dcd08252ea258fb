"""SIGINT / SIGTERM that no C library can swallow.

CasADi (IPOPT) turns a KeyboardInterrupt raised inside its callbacks into a solver status and
returns normally, so a Ctrl-C during a solve would otherwise end as a finished run with a
changed answer. The handlers here record the signal before raising; :func:`check`, called after
every stage, every forked item and before results are renamed into place, raises again.
"""

from __future__ import annotations

import signal

_pending: int | None = None


class Terminated(BaseException):
    """SIGTERM, raised like KeyboardInterrupt so that every ``finally`` cleans up."""


def _raise(signum: int):
    if signum == signal.SIGTERM:
        raise Terminated()
    raise KeyboardInterrupt()


def handler(signum, frame):
    global _pending
    _pending = signum
    _raise(signum)


def pending() -> int | None:
    """The signal that arrived since :func:`install`, if any."""
    return _pending


def check() -> None:
    """Raise KeyboardInterrupt / Terminated if a signal arrived, even one a solver swallowed."""
    if _pending is not None:
        _raise(_pending)


def install() -> dict:
    """Install the handlers (main thread only); returns the previous ones for :func:`restore`."""
    global _pending
    _pending = None
    return {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}


def restore(previous: dict) -> None:
    global _pending
    for s, h in previous.items():
        signal.signal(s, h)
    _pending = None
