"""Helpers for hand-written tests of phverify cases.

    from phverify.testing import assert_holds

    def test_my_model_has_the_turnpike():
        assert_holds("cases/my_model.py", "ddr", "turnpike")

:func:`assert_holds` asserts that the property holds (``proved`` or ``passed``);
:func:`assert_expected` asserts that the finding matches the case's expectation (its
``expect`` entry, or a failure that the paper predicts); both fail with the finding's
evidence and counterexample. The case may be a path, a :class:`~phverify.Case` or a
:class:`~phverify.CaseResult` from :func:`phverify.check` (then nothing is recomputed).
"""
from __future__ import annotations

import json

__all__ = ["assert_holds", "assert_expected", "verdict", "describe"]


def _result(case, scheme: str, prop: str, **kwargs):
    from phverify.api import check
    from phverify.core.errors import DeclarationError
    from phverify.properties import ALIASES, BY_NAME, GROUPS, groups_needed
    from phverify.run.pipeline import CaseResult
    prop = ALIASES.get(prop, prop)
    if prop not in BY_NAME:
        raise DeclarationError(f"unknown property {prop!r}", f"use one of {', '.join(BY_NAME)}")
    if isinstance(case, CaseResult):
        return case
    checks = kwargs.pop("checks", None)
    if checks is None:
        needed = groups_needed([prop])
        checks = [g for g in GROUPS if g == "structure" or g in needed]
    return check(case, schemes=[scheme], checks=checks, **kwargs)


def describe(result, scheme: str, prop: str) -> str:
    """The finding of (scheme, prop) as a few lines: status, expectation, evidence,
    counterexample and, for the turnpike, solver advice."""
    from phverify.properties import ALIASES
    from phverify.properties.turnpike import advice_for
    prop = ALIASES.get(prop, prop)
    finding = result.finding(scheme, prop)
    if finding is None:
        return f"{result.name}: {scheme} {prop}: not checked"
    e = result.expectation(scheme, finding)
    lines = [f"{result.name}: {scheme} {prop}: {finding.status.value} "
             f"(expected {e.expected}{', by ' + e.by if e.by else ''}"
             f"{', from the case' if e.source == 'case' else ''})",
             f"evidence: {' '.join(finding.evidence.split())}"]
    ce = finding.details.get("counterexample")
    if ce:
        shown = {k: ce[k] for k in ("x0", "u", "xN", "N") if k in ce}
        lines.append(f"counterexample: {json.dumps(shown, default=str)}")
        if ce.get("exact"):
            lines.append(f"counterexample (exact): {json.dumps(ce['exact'], default=str)}")
    advice = advice_for(finding)
    if advice:
        lines.append(f"solver advice: {advice}")
    return "\n".join(lines)


def verdict(result, scheme: str, prop: str) -> tuple[str, str]:
    """('pass' | 'fail' | 'xfail' | 'skip', message) of one finding against its expectation."""
    from phverify.run.pipeline import matches
    sr = result.schemes.get(scheme)
    if sr is None:
        return "skip", f"{scheme} was not analysed"
    if sr.unsupported:
        return "skip", f"{scheme} cannot analyse {result.name}: {sr.unsupported}"
    finding = result.finding(scheme, prop)
    if finding is None:
        return "skip", f"{prop} was not checked"
    e = result.expectation(scheme, finding)
    text = describe(result, scheme, prop)
    if not matches(e.expected, finding.status):
        return "fail", text
    if finding.status.value == "skipped":
        return "skip", " ".join(finding.evidence.split())
    if finding.status.value in ("not-applicable", "vacuous"):
        return "skip", f"{finding.status.value}: {' '.join(finding.evidence.split())[:300]}"
    if e.source == "observation":
        if finding.status.holds:
            return "pass", text
        return "xfail", f"observation ({e.by}): {' '.join(finding.evidence.split())[:300]}"
    if not finding.status.holds:
        why = f"expected: {e.by}" if e.by else f"expected {e.expected} (case)" + (
            f", predicted by {finding.expected_by}" if finding.expected_by else "")
        return "xfail", f"{why}: {' '.join(finding.evidence.split())[:300]}"
    return "pass", text


def assert_holds(case, scheme: str, prop: str, **check_kwargs):
    """Assert that ``prop`` holds (proved or passed) for ``scheme``; returns the finding.
    ``check_kwargs`` go to :func:`phverify.check` (step, seed, horizons, timeout, checks)."""
    result = _result(case, scheme, prop, **check_kwargs)
    finding = result.finding(scheme, prop)
    if finding is None or not finding.status.holds:
        raise AssertionError(describe(result, scheme, prop) if finding else
                             f"{result.name}: {scheme} {prop} was not checked"
                             + (f" ({result.schemes[scheme].unsupported})" if scheme in result.schemes
                                and result.schemes[scheme].unsupported else ""))
    return finding


def assert_expected(case, scheme: str, prop: str, **check_kwargs):
    """Assert that the finding matches the case's expectation; returns the finding."""
    result = _result(case, scheme, prop, **check_kwargs)
    outcome, message = verdict(result, scheme, prop)
    if outcome == "fail" or result.finding(scheme, prop) is None:
        raise AssertionError(message)
    return result.finding(scheme, prop)
