"""A violation of the dissipation inequality found against a *sampled* c refutes the estimate
of c, not strict dissipativity: the constant is lowered and the search repeated, never reported
as a failure; against a rigorous c the violation stays a counterexample."""
import dataclasses
from pathlib import Path

import pytest

import phverify
import phverify.properties.strict_dissipativity as sd
from phverify.core.findings import Status
from phverify.properties import assumption_8
from phverify.properties.spec import SchemeContext

CASES = Path(__file__).resolve().parents[2] / "cases"


def _context():
    case = phverify.load_case(CASES / "paper_example_2.py")
    model = phverify.discretize(case.system, "ddr", case.step)
    box = phverify.core.region.Box.around([case.problem.x0, case.problem.xN], model.n)
    return SchemeContext(model, case.problem, box, 0)


def _inflated(rigorous: bool, factor: float = 3.0):
    def constant(ctx, region=None):
        true = assumption_8.manifold_constant(ctx, region)
        return dataclasses.replace(true, c=factor * true.c, exact=False,
                                   certified=factor * true.c if rigorous else None, sampled=factor * true.c)
    return constant


@pytest.mark.slow
def test_an_overestimated_sampled_constant_is_lowered_not_reported_failed(monkeypatch):
    ctx = _context()
    true_c = assumption_8.manifold_constant(ctx).c
    monkeypatch.setattr(sd, "manifold_constant", _inflated(rigorous=False))
    finding = sd.check(ctx)
    assert finding.status is Status.PASSED, finding.evidence      # not failed: the estimate was wrong, not the system
    assert "lowered" in finding.details["c_method"] and finding.notes[0].startswith("The sampled estimate")
    # lowered to (about) the true constant: the certified lower bound of Example 2's c, within 10 %
    assert 0.9 * true_c <= finding.details["c"] <= 1.1 * true_c
    # and the shared estimate that the turnpike's bound C uses is the lowered one
    assert ctx.facts.constants[ctx.region].c == finding.details["c"]


@pytest.mark.slow
def test_a_violation_of_a_rigorous_constant_stays_a_counterexample(monkeypatch):
    ctx = _context()
    monkeypatch.setattr(sd, "manifold_constant", _inflated(rigorous=True))
    finding = sd.check(ctx)
    assert finding.status is Status.FAILED and finding.details["counterexample"] is not None
