"""Findings: the typed result of every check, with how it was established.

Status vocabulary (docs/design.md, "Statuses"): ``proved`` (symbolic identity or exact
rational arithmetic), ``passed`` (numerical evidence, stated), ``failed`` (a reproducible
counterexample), ``inconclusive`` (with the reason), ``not-applicable`` (a hypothesis of the
result fails, named in the evidence: the case is outside the theory, not a counterexample to
it), ``vacuous`` (true for a trivial reason, e.g. M = R^n so dist = 0, said as such and never
counted as proved or passed), ``skipped``, ``error``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

VECTOR_SHOWN = 12       # evidence prints a vector's entries up to this length, else its first few


def vector_text(values) -> str:
    """A vector for a one-line message: all of it up to VECTOR_SHOWN entries, else its first
    VECTOR_SHOWN - 2 entries, '...', the last one and the length (a 1000-state x_N is not a message)."""
    items = list(values)
    if len(items) <= VECTOR_SHOWN:
        return str(items)
    head = ", ".join(str(v) for v in items[:VECTOR_SHOWN - 2])
    return f"[{head}, ..., {items[-1]}] ({len(items)} entries)"


class Status(str, Enum):
    PROVED = "proved"
    PASSED = "passed"
    FAILED = "failed"
    INCONCLUSIVE = "inconclusive"
    SKIPPED = "skipped"
    ERROR = "error"
    NOT_APPLICABLE = "not-applicable"
    VACUOUS = "vacuous"

    @property
    def holds(self) -> bool:
        """True for ``proved`` and ``passed``."""
        return self in (Status.PROVED, Status.PASSED)


@dataclass
class Finding:
    """One property's verdict. ``details`` is its JSON (serialisable); ``payload``, when a
    property has one, is the same result as a typed object for the report, figures and study."""

    name: str
    status: Status
    evidence: str
    details: dict[str, Any] = field(default_factory=dict)
    formulas: list[tuple[str, str]] = field(default_factory=list)  # (label, LaTeX)
    notes: list[str] = field(default_factory=list)
    figures: list[tuple[str, str]] = field(default_factory=list)  # (caption, path relative to report)
    payload: Any = field(default=None, repr=False)  # the property's typed result (e.g. a TurnpikeSweep), not JSON
    expected_by: str | None = None   # the paper's result that predicts this outcome, e.g. "Proposition 4"
    observation: str | None = None   # why no result predicts this property here: reported, not counted
    result: str | None = None        # the paper's result actually applied, when not the property's usual one

    def to_json(self) -> dict[str, Any]:
        """The finding as JSON: status, evidence, the details and the predicting result."""
        out = {"status": self.status.value, "evidence": self.evidence, **self.details}
        if self.expected_by:
            out["expected_by"] = self.expected_by
        if self.observation:
            out["observation"] = self.observation
        return out


def skipped(name: str, reason: str) -> Finding:
    return Finding(name, Status.SKIPPED, reason)
