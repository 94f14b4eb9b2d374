"""Every property check can fail (issue 5): each is fed a deliberately wrong discrete model
and must report `failed` for the right reason."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import phverify
from phverify.core.findings import Status
from phverify.core.region import Box
from phverify.properties import (
    assumption_8,
    energy_balance,
    invertibility,
    manifold,
    steady_state,
    strict_dissipativity,
    turnpike,
)
from phverify.properties.spec import SchemeContext

CASES = Path(__file__).resolve().parents[2] / "cases"
ROTATION = sp.Matrix([[0, 1, 0], [-1, 0, 0], [0, 0, 1]])   # a rotation of the (p1, p2) plane


@pytest.fixture(scope="module")
def example_1():
    return phverify.load_case(CASES / "paper_example_1.py")


def context(model, problem=None, n=3):
    return SchemeContext(model, problem, Box.around([problem.x0, problem.xN] if problem else [], n), 0)


def rotated_manifold(model):
    """The right dynamics and costs, but F (hence M) rotated away from the true factor."""
    L = dataclasses.replace(model.linear, Fx=model.linear.Fx * ROTATION, normal=model.linear.normal * ROTATION)
    return dataclasses.replace(model, linear=L, manifold_map=L.Fx * model.system.x)


def run(ctx, *checks):
    for check in checks:
        ctx.findings[check.NAME] = check.check(ctx)
    return ctx.findings


def test_invertibility_fails_for_a_singular_J_minus(example_1):
    model = phverify.discretize(example_1.system, "ddr", 1)
    bad = dataclasses.replace(model, det_J_minus=sp.Integer(0))
    assert invertibility.check(context(bad)).status is Status.FAILED


def test_energy_balance_fails_for_a_wrong_sign_in_the_output(example_1):
    model = phverify.discretize(example_1.system, "ddr", 1)
    L = dataclasses.replace(model.linear, Cy=-model.linear.Cy)
    z = list(model.states) + list(model.inputs)
    from phverify.core.qq import linear_forms
    bad = dataclasses.replace(model, linear=L, output=linear_forms(sp.Matrix.hstack(L.Cy, L.Dy), z))
    finding = energy_balance.check(context(bad))
    assert finding.status is Status.FAILED and "W != 0" in finding.evidence
    ce = finding.details["counterexample"]
    point = {s: sp.Rational(v) for s, v in zip(z, ce["x"] + ce["u"])}
    value = energy_balance.residual(bad).xreplace(point)     # the residual of the maps shown, at that point
    assert value == sp.Rational(ce["residual"]) != 0


def test_energy_balance_fails_for_a_wrong_factor_in_J_minus(example_1):
    """The DDR step built with J_- = I - h K Q (factor 1 instead of 1/2)."""
    system = example_1.system
    K = (system.J - system.R) * system.Q
    wrong_inv = (sp.eye(3) - K).inv()
    A = 2 * wrong_inv - sp.eye(3)
    model = phverify.discretize(system, "ddr", 1)
    z = list(model.states) + list(model.inputs)
    from phverify.core.qq import linear_forms
    L = dataclasses.replace(model.linear, A=A, Cy=system.B.T * system.Q * A)
    bad = dataclasses.replace(model, linear=L, next_state=linear_forms(sp.Matrix.hstack(L.A, L.Bd), z),
                              output=linear_forms(sp.Matrix.hstack(L.Cy, L.Dy), z))
    assert energy_balance.check(context(bad)).status is Status.FAILED


def test_manifold_fails_when_rotated(example_1):
    model = phverify.discretize(example_1.system, "ddr", 1)
    finding = manifold.check(context(rotated_manifold(model)))
    assert finding.status is Status.FAILED and "dissipation factor" in finding.evidence


def test_assumption_8_does_not_apply_to_full_rank_damping():
    x1, x2 = sp.symbols("x1 x2")
    system = phverify.PHSystem(states=(x1, x2), J=[[0, 1], [-1, 0]], R=sp.eye(2), Q=sp.eye(2), B=[[1], [0]])
    ctx = context(phverify.discretize(system, "ddr", 1), n=2)
    findings = run(ctx, energy_balance, manifold, assumption_8)
    a8 = findings["assumption_8"]
    assert a8.status is Status.NOT_APPLICABLE and "s = dim ker DF = 0" in a8.evidence   # outside, not refuted


def test_strict_dissipativity_fails_with_a_counterexample_for_a_rotated_manifold(example_1):
    model = rotated_manifold(phverify.discretize(example_1.system, "ddr", 1))
    ctx = context(model, example_1.problem)
    finding = strict_dissipativity.check(ctx)
    assert finding.status is Status.FAILED
    ce = finding.details["counterexample"]
    # replay independently: at x the true dissipation is small but the rotated distance is not
    x = np.array(ce["x0"])
    true_model = phverify.discretize(example_1.system, "ddr", 1)
    F_true = np.array(true_model.linear.Fx.evalf(), dtype=float) @ x
    F_rot = np.array(model.linear.Fx.evalf(), dtype=float) @ x
    assert np.linalg.norm(F_true) < np.linalg.norm(F_rot) or finding.details["sampled"]["worst_slack"] < 0


def test_steady_state_fails_when_the_dissipation_is_doubled():
    """With R = I every non-zero steady state dissipates, so l = d at steady states is a real test."""
    x1, x2 = sp.symbols("x1 x2")
    system = phverify.PHSystem(states=(x1, x2), J=[[0, 1], [-1, 0]], R=sp.eye(2), Q=sp.eye(2), B=[[1], [0]])
    model = phverify.discretize(system, "ddr", 1)
    assert steady_state.check(context(model, n=2)).status is Status.PROVED
    bad = dataclasses.replace(model, linear=dataclasses.replace(model.linear, W=2 * model.linear.W))
    finding = steady_state.check(context(bad, n=2))
    assert finding.status is Status.FAILED and not finding.details["cost_equals_dissipation"]


def test_turnpike_fails_for_a_rotated_manifold(example_1):
    """The optimal trajectories rest on the true M, at positive distance from the rotated one:
    the sums grow linearly in N."""
    model = rotated_manifold(phverify.discretize(example_1.system, "ddr", 1))
    problem = phverify.TransitionProblem(x0=example_1.problem.x0, xN=example_1.problem.xN, u_max=50,
                                         horizons=(10, 20, 40))
    ctx = context(model, problem)
    run(ctx, manifold, assumption_8)
    finding = turnpike.check(ctx)
    assert finding.status is Status.FAILED
    assert "exceeds C" in finding.evidence
    ce = finding.details["counterexample"]
    assert ce["sum_dist2"] > ce["C"] and ce["N"] in problem.horizons


def test_a_horizon_certified_unreachable_is_never_solved(tmp_path):
    """A 20-state chain with one input cannot reach a generic x_N in N < 20 steps (the reachable
    subspace has dimension N): the rank certificate modulo a prime says so before any solve, so both
    horizons are dropped with the reason and no solve ran."""
    from phverify.properties import turnpike
    system = phverify.mass_spring_damper_chain(10, wall=True)
    assert system.n >= turnpike.LP_FIRST_FROM
    n = system.n
    problem = phverify.TransitionProblem(x0=(1,) + (0,) * (n - 1), xN=(0,) * (n - 1) + (1,), u_max=50,
                                         horizons=(4, 8))
    model = phverify.discretize(system, "ddr", 1)
    ctx = context(model, problem, n)
    ctx.extend_horizons = False
    finding = turnpike.check(ctx)
    assert finding.status is Status.INCONCLUSIVE and "no horizon can reach x_N" in finding.evidence
    assert set(finding.details["unreachable"]) == {"4", "8"}
    assert "reachable subspace" in finding.details["unreachable"]["4"]
    assert "modulo the prime" in finding.details["unreachable"]["4"]


def test_a_large_linear_model_asks_the_lp_only_where_the_structured_qp_fails(monkeypatch):
    """From turnpike.LP_FIRST_FROM states on: where the structured QP solves the horizon no LP runs;
    where it cannot (|u| <= 1e-3 cannot move a 20-state chain to rest in 40 steps) the LP decides
    before any NLP solver is built, and the horizon is dropped with the bounds named."""
    import phverify.ocp.transcription as transcription
    from phverify.core.cache import RUN_CACHE
    from phverify.properties import turnpike
    calls = []
    real = transcription.reachable
    monkeypatch.setattr(transcription, "reachable", lambda *a: calls.append(a[-1]) or real(*a))
    RUN_CACHE.clear()
    system = phverify.mass_spring_damper_chain(10, wall=True)
    n = system.n
    model = phverify.discretize(system, "ddr", 1)
    x0 = (1,) + (0,) * (n - 1)
    solvable = phverify.TransitionProblem(x0=x0, xN=(0,) * n, u_max=50, horizons=(40,))
    assert turnpike._lp_unreachable(context(model, solvable, n), 40) is False and calls == []
    tight = phverify.TransitionProblem(x0=x0, xN=(0,) * n, u_max=1e-3, horizons=(40,))
    assert turnpike._lp_unreachable(context(model, tight, n), 40) is True and calls == [40]
    with pytest.raises(transcription.UnreachableError, match=r"\|u_i\| <= 0.001"):
        transcription.check_reachable(model, tight, 40)
    assert calls == [40]
