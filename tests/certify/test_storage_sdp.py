"""The semidefinite search for other quadratic storage functions (issue 10): its LMI data against an
independent derivation from the scheme's output, every certificate re-checked exactly here, and the
LMI's verdicts against Theorem 9 (DDR) and Proposition 4 (midpoint) on random pH systems."""
import os

import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings

import phverify
from phverify.core.qq import ldl_psd
from phverify.numeric.geometry import derive_manifold
from phverify.strategies import linear_ph_systems, steps

pytest.importorskip("cvxpy")
from phverify.certify.storage_sdp import lmi, lmi_data, search  # noqa: E402

# each example solves SDPs or exact eliminations: 10 by default, 12x more under PHVERIFY_PROFILE=thorough
EXAMPLES = 10 * (12 if os.environ.get("PHVERIFY_PROFILE") == "thorough" else 1)
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _supply_from_output(model) -> sp.Matrix:
    """z^T L z = h u^T y with y = Cy x + Dy u (the supply rate of Lemma 3 / Lemma 6), symmetrised."""
    lin, h, n = model.linear, model.step, model.n
    top = sp.Matrix.hstack(sp.zeros(n, n), h * lin.Cy.T / 2)
    bottom = sp.Matrix.hstack(h * lin.Cy / 2, h * (lin.Dy + lin.Dy.T) / 2)
    return sp.Matrix.vstack(top, bottom)


def _recheck(model, normal, found) -> None:
    """A certificate (P, c^2) is a proof only if P >= 0 and LMI(P, c^2) >= 0 hold exactly."""
    N = sp.Matrix(normal)
    Pi = N.T * (N * N.T).inv() * N
    L, AB, _, _ = lmi_data(model)
    P, c2 = sp.Matrix([[sp.Rational(v) for v in row] for row in found.to_json()["P"]]), sp.Rational(found.c2_certified)
    assert c2 > 0 and ldl_psd(P).psd
    assert ldl_psd(lmi(L, AB, P, c2, Pi, model.n, model.m)).psd


@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
def test_lmi_data_is_the_supply_rate(scheme):
    model = phverify.discretize(phverify.load_case("cases/paper_example_1.py").system, scheme, 1)
    L, _, _, exact = lmi_data(model)
    assert exact and (L - _supply_from_output(model)).is_zero_matrix


def test_example_1_ddr_certificate_is_the_hamiltonian():
    """Example 1, DDR, h = 1: the SDP's optimum is c^2 = 12/25, the exact decision's value with storage H
    (the exact Schur-complement decision for storage H gives the same value), and it is certified with P = Q."""
    model = phverify.discretize(phverify.load_case("cases/paper_example_1.py").system, "ddr", 1)
    normal = derive_manifold(model).normal
    found = search(model, normal)
    assert found.status == "certified" and found.c2_certified == sp.Rational(12, 25)
    _recheck(model, normal, found)


@SETTINGS
@given(linear_ph_systems(dissipative=True), steps())
def test_ddr_sdp_reaches_at_least_the_hamiltonians_constant(system, h):
    """Theorem 9: P = Q is feasible for the DDR, so the SDP optimum is at least the exact c^2 of storage
    H (up to the solver's accuracy), and a certificate, when found, passes the exact re-check."""
    from phverify.certify.linear_decision import decide_model
    model = phverify.discretize(system, "ddr", h)
    normal = derive_manifold(model).normal
    if normal.rows == 0:
        return
    found = search(model, normal)
    exact_c2 = float(decide_model(model, normal).c2)
    assert found.status in ("certified", "inconclusive")
    if found.g_sdp is not None:
        assert found.g_sdp >= exact_c2 * (1 - 1e-4) - 1e-7
    if found.status == "certified":
        _recheck(model, normal, found)


@SETTINGS
@given(linear_ph_systems(dissipative=True), steps())
def test_midpoint_lmi_agrees_with_proposition_4(system, h):
    """Proposition 4: with ran B not inside M the midpoint rule is strictly dissipative for no storage
    function, so the search never certifies one (and its optimum, when accurate, is ~0)."""
    model = phverify.discretize(system, "midpoint", h)
    normal = derive_manifold(model).normal
    if normal.rows == 0 or (normal * system.B).is_zero_matrix:
        return
    found = search(model, normal)
    assert found.status in ("none-found", "inconclusive")
    assert found.c2_certified is None


@pytest.mark.parametrize("h", [1, sp.Rational(1, 2)])
def test_example_1_midpoint_no_storage_function(h):
    """Example 1's midpoint rule (ran B not inside M, Proposition 4): no quadratic storage P >= 0
    reaches the probe's c^2 > 0, so the search must never certify one. Whether the conic solver
    also proves infeasibility (none-found) or stops short of it (inconclusive) depends on its
    version (cvxpy 1.9 / clarabel 0.11 stop short at h = 1): both are honest, a certificate is not."""
    model = phverify.discretize(phverify.load_case("cases/paper_example_1.py").system, "midpoint", h)
    found = search(model, derive_manifold(model).normal)
    assert found.status in ("none-found", "inconclusive") and found.c2_certified is None
    if found.status == "none-found":
        assert "certificate of infeasibility" in found.evidence
