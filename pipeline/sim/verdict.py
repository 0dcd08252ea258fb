"""How far a plan is known to be optimal: a kind code checks, plus a message people read.

Code branches on ``Verdict.kind`` (an enum), never on the words; ``Verdict.message`` is the sentence
the report and summary.json show (``str(verdict)`` gives it, so templates print it unchanged).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class VerdictKind(str, Enum):
    """What was shown of a plan (values are the machine-readable names in summary.json)."""

    VERIFIED = "verified"              # a structure refined and its optimality conditions hold
    NOT_VERIFIED = "not_verified"      # refined, but a condition failed (the message says which)
    NOT_CHECKED = "not_checked"        # refined, the conditions were not evaluated
    DIRECT = "direct"                  # a grid solution only: no structure refined
    GIVEN = "given"                    # a reference motion the user gave: nothing to verify


@dataclass(frozen=True)
class Verdict:
    """A plan's verdict.

    Attributes
    ----------
    kind : VerdictKind   what code reads
    message : str        the sentence for people (e.g. 'bang-bang, maximum principle verified')
    """

    kind: VerdictKind
    message: str

    @property
    def verified(self) -> bool:
        return self.kind is VerdictKind.VERIFIED

    def __str__(self) -> str:
        return self.message


GIVEN_REFERENCE = Verdict(VerdictKind.GIVEN, "given reference")
