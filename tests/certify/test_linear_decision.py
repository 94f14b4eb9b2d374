"""The exact strict-dissipativity decision from the Schur complement of the dissipation form,
against Theorem 9 (DDR), Proposition 4 (midpoint) and hand-derived cases."""
import os

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings

import phverify
from phverify.certify.linear_decision import decide, decide_model
from phverify.numeric.geometry import derive_manifold
from phverify.run.case import load_case
from phverify.schemes import zoh as exact
from phverify.strategies import linear_ph_systems, steps

# each example solves SDPs or exact eliminations: 12 by default, 12x more under PHVERIFY_PROFILE=thorough
EXAMPLES = 12 * (12 if os.environ.get("PHVERIFY_PROFILE") == "thorough" else 1)
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _in_subspace(B: sp.Matrix, normal: sp.Matrix) -> bool:
    return normal.rows == 0 or (normal * B).is_zero_matrix


@SETTINGS
@given(linear_ph_systems(dissipative=True), steps())
def test_ddr_always_strictly_dissipative(system, h):
    """Theorem 9: the DDR is strictly dissipative w.r.t. its M (constant c)."""
    model = phverify.discretize(system, "ddr", h)
    d = decide_model(model)
    assert d.status == "proved" and d.exact
    if derive_manifold(model).normal.rows:
        assert d.c2 > 0


@SETTINGS
@given(linear_ph_systems(dissipative=True), steps())
def test_midpoint_fails_iff_range_of_B_leaves_M(system, h):
    """Proposition 4: the midpoint rule is strictly dissipative (storage H, w.r.t. M) iff ran B lies in M."""
    model = phverify.discretize(system, "midpoint", h)
    normal = derive_manifold(model).normal
    d = decide_model(model)
    assert d.status == ("proved" if _in_subspace(system.B, normal) else "failed")
    if d.status == "failed":
        x, u = (sp.Matrix(v) for v in d.counterexample)
        z = sp.Matrix.vstack(x, u)
        assert (z.T * model.linear.W * z)[0, 0] == 0           # dissipates nothing ...
        assert not (normal * x).is_zero_matrix                  # ... off M
        # the energy balance of the model at that point: H(x+) - H(x) = l(x, u) exactly
        L = model.linear
        xp = L.A * x + L.Bd * u
        Q = system.Q
        dH = ((xp.T * Q * xp)[0, 0] - (x.T * Q * x)[0, 0]) / 2
        assert sp.nsimplify(dH - (z.T * model.stage_cost_matrix() * z)[0, 0]) == 0


def test_hand_derived_constant():
    """d(x, u) = (x1 + u)^2 + x2^2 (n = 2, m = 1): min over u is x2^2, so w.r.t. M = {x2 = 0} the best
    c^2 is 1; w.r.t. M = {x1 = 0} it fails with x = (1, 0), u = -1; with M = {x1 + x2 = 0}: the
    Schur kernel (1, 0) is not in M, fails."""
    W = sp.Matrix([[1, 0, 1], [0, 1, 0], [1, 0, 1]])
    d = decide(W, sp.Matrix([[0, 1]]), 2)
    assert d.status == "proved" and d.c2 == 1
    d = decide(W, sp.Matrix([[1, 0]]), 2)
    assert d.status == "failed" and d.counterexample == ([1, 0], [-1])
    d = decide(sp.Matrix([[2, 1, 0], [1, 1, 0], [0, 0, 0]]), sp.Matrix([[1, 0], [0, 1]]), 2)
    # S = [[2,1],[1,1]], M = {0}: c^2 = lambda_min(S) = (3 - sqrt 5)/2, irrational; certified below it
    assert d.status == "proved"
    assert float(d.c2) == pytest.approx((3 - 5 ** 0.5) / 2, rel=1e-12)
    assert d.c2_certified.is_Rational and d.c2_certified <= d.c2


def test_indefinite_form_fails():
    d = decide(sp.Matrix([[1, 0], [0, -1]]), sp.Matrix([[1]]), 1)
    assert d.status == "failed"


def test_example_1_and_the_exact_scheme():
    case = load_case("cases/paper_example_1.py")
    assert decide_model(phverify.discretize(case.system, "ddr", 1)).c2 == sp.Rational(12, 25)
    mid = decide_model(phverify.discretize(case.system, "midpoint", 1))
    assert mid.status == "failed"
    for h in (sp.Integer(1), sp.Rational(1, 10)):
        model = exact.discretize(case.system, h)
        on_m0 = decide_model(model, np.array([[1.0, -1.0, 0.0]]))     # M_0 = ker R^{1/2} Q = {p1 = p2}
        assert on_m0.status == "passed" and not on_m0.exact and on_m0.c > 0
        off = decide_model(model, np.array([[1.0, 0.0, 0.0]]))        # {p1 = 0}: fails
        assert off.status == "failed"
