"""Discrete energy balances of both schemes on random linear pH systems, checked
(a) by the verifier's own proof, (b) against the formulas of docs/design.md recomputed here
independently in exact arithmetic, (c) against a numpy solve of the midpoint rule,
and (d) for soundness: a wrong model must be reported ``failed``."""
import dataclasses

import numpy as np
import pytest
import sympy as sp
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import phverify
from phverify import PHSystem, discretize
from phverify.core.findings import Status
from phverify.core.region import Box
from phverify.properties import energy_balance
from phverify.properties.spec import SchemeContext
from phverify.strategies import (
    inputs,
    linear_ph_systems,
    nonlinear_ph_systems,
    pd_matrices,
    psd_matrices,
    skew_matrices,
    states,
    steps,
)

SCHEMES = st.sampled_from(["ddr", "midpoint"])


def context(model):
    return SchemeContext(model, None, Box.around([], model.n), 0)


def at(expr, model, x, u):
    point = dict(zip(model.states, x)) | dict(zip(model.inputs, u))
    return sp.sympify(expr).xreplace(point) if not isinstance(expr, sp.MatrixBase) else expr.xreplace(point)


def design_formulas(system, scheme, h, x, u):
    """x_{k+1}, l and d at (x, u) straight from docs/design.md, in exact rationals."""
    J, R, Q, B, n = system.J, system.R, system.Q, system.B, system.n
    x, u = sp.Matrix(x), sp.Matrix(u)
    K = J - R
    Jm = sp.eye(n) - h / 2 * K * Q
    Jp = sp.eye(n) + h / 2 * K * Q
    if scheme == "midpoint":
        x_next = Jm.LUsolve(Jp * x + h * B * u)
        v = Q * Jm.LUsolve(2 * x + h * B * u)
        y = B.T * v / 2
        d = h / 4 * (v.T * R * v)[0, 0]
    else:
        x_aut = Jm.LUsolve(Jp * x)
        x_next = x_aut + h * B * u
        y = B.T * Q * x_aut + h / 2 * B.T * Q * B * u
        v = Q * Jm.LUsolve(x)
        d = h * (v.T * R * v)[0, 0]
    return x_next, h * (u.T * y)[0, 0], d


@given(system=linear_ph_systems(), h=steps(), scheme=SCHEMES, data=st.data())
def test_energy_balance_proved_and_independently_true(system, h, scheme, data):
    model = discretize(system, scheme, h)
    finding = energy_balance.check(context(model))
    assert finding.status is Status.PROVED, finding.evidence

    x = data.draw(states(system), label="x")
    u = data.draw(inputs(system), label="u")
    x_next = at(model.next_state, model, x, u)
    l_model = at(model.stage_cost, model, x, u)
    d_model = at(model.dissipation, model, x, u)
    H = system.hamiltonian
    # the identity H(x+) - H(x) = l - d, exactly, on the model's own maps
    assert H(x_next) - H(sp.Matrix(x)) - (l_model - d_model) == 0
    # ... and the model's maps are the formulas of docs/design.md (recomputed independently)
    x_ref, l_ref, d_ref = design_formulas(system, scheme, h, x, u)
    assert (x_next - x_ref).is_zero_matrix
    assert l_model == l_ref
    assert d_model == d_ref
    assert d_ref >= 0
    assert H(x_ref) - H(sp.Matrix(x)) - (l_ref - d_ref) == 0


@given(system=linear_ph_systems(dissipative=False), h=steps(), scheme=SCHEMES, data=st.data())
def test_lossless_systems_dissipate_nothing(system, h, scheme, data):
    model = discretize(system, scheme, h)
    x = data.draw(states(system))
    u = data.draw(inputs(system))
    assert at(model.dissipation, model, x, u) == 0


@given(system=linear_ph_systems(), h=steps(), data=st.data())
def test_midpoint_step_matches_numpy_solve(system, h, data):
    model = discretize(system, "midpoint", h)
    x = np.array(data.draw(states(system, exact=False)))
    u = np.array(data.draw(inputs(system, exact=False)))
    J, R, Q, B = (np.array(M.evalf(), dtype=float) for M in (system.J, system.R, system.Q, system.B))
    K = (J - R) @ Q
    eye = np.eye(system.n)
    hf = float(h)
    expected = np.linalg.solve(eye - hf / 2 * K, (eye + hf / 2 * K) @ x + hf * B @ u)
    f = sp.lambdify([model.states, model.inputs], model.next_state, "numpy")
    got = np.asarray(f(x, u), dtype=float).ravel()
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10)


@given(system=linear_ph_systems(dissipative=True), h=steps(), scheme=SCHEMES)
@pytest.mark.slow
def test_wrong_dissipation_form_is_reported_failed(system, h, scheme):
    model = discretize(system, scheme, h)
    n, m = model.n, model.m
    wrong = dataclasses.replace(model, dissipation=sp.Integer(0),       # as a scheme of one's own: no step coordinates
                                linear=dataclasses.replace(model.linear, W=sp.zeros(n + m, n + m), step=None))
    finding = energy_balance.check(context(wrong))
    assert finding.status is Status.FAILED, finding.evidence
    # the reported counterexample really violates the wrong model's balance
    cx = finding.details["counterexample"]
    x, u = sp.Matrix(cx["x"]), sp.Matrix(cx["u"])
    L = model.linear
    x_next = L.A * x + L.Bd * u
    supplied = h * (u.T * (L.Cy * x + L.Dy * u))[0, 0]
    assert system.hamiltonian(x_next) - system.hamiltonian(x) - supplied != 0


@given(system=linear_ph_systems(dissipative=True), h=steps(), scheme=SCHEMES)
@pytest.mark.slow
def test_wrong_dissipation_symbolic_path_is_reported_failed(system, h, scheme):
    model = discretize(system, scheme, h)
    wrong = dataclasses.replace(model, dissipation=sp.Integer(0), linear=None)
    assert energy_balance.check(context(wrong)).status is Status.FAILED


@given(system=linear_ph_systems(n=st.integers(1, 3)), h=steps(), scheme=SCHEMES)
@pytest.mark.slow
def test_symbolic_path_agrees_with_exact_path(system, h, scheme):
    model = discretize(system, scheme, h)
    assert energy_balance.check(context(dataclasses.replace(model, linear=None))).status is Status.PROVED


@given(system=linear_ph_systems(n=st.integers(2, 4)), h=steps(), data=st.data())
def test_wrong_step_map_is_reported_failed(system, h, data):
    """Explicit Euler x+ = x + h (J - R) Q x + h B u does not conserve the pH energy
    balance exactly (it gains h^2 ||K Q x||_Q^2 / 2 > 0 for R = 0 and x with KQx != 0)."""
    lossless = PHSystem(states=system.states, J=system.J, R=sp.zeros(system.n, system.n), Q=system.Q, B=system.B)
    assume(not lossless.J.is_zero_matrix)
    model = discretize(lossless, "midpoint", h)
    euler = sp.eye(system.n) + h * lossless.J * lossless.Q
    wrong = dataclasses.replace(model, linear=dataclasses.replace(model.linear, A=euler))
    assert energy_balance.check(context(wrong)).status is Status.FAILED


@given(n=st.integers(1, 4), data=st.data(), h=steps())
def test_lemma1_j_minus_invertible_for_psd_q(n, data, h):
    """Lemma 3: det(I - (h/2)(J - R) Q) != 0 for J skew, R >= 0 and Q >= 0 (any rank,
    singular included). Decided by an exact determinant."""
    J = data.draw(skew_matrices(n), label="J")
    R = data.draw(psd_matrices(n), label="R")
    Q = data.draw(psd_matrices(n), label="Q")
    Jm = sp.eye(n) - h / 2 * (J - R) * Q
    det = Jm.det(method="bareiss")
    assert det.is_Rational and det != 0
    # stronger, and what invertibility.py relies on: det J_- >= 1, since KQ has the
    # non-zero eigenvalues of Q^{1/2} K Q^{1/2}, whose symmetric part -Q^{1/2} R Q^{1/2} <= 0
    assert det >= 1


@given(n=st.integers(1, 4), data=st.data())
def test_strategies_build_the_structure_they_promise(n, data):
    J = data.draw(skew_matrices(n))
    assert (J + J.T).is_zero_matrix
    rank = data.draw(st.integers(0, n))
    R = data.draw(psd_matrices(n, rank))
    assert R == R.T and R.rank() == rank
    assert all(e.is_Rational for e in R)
    assert np.linalg.eigvalsh(np.array(R.evalf(), dtype=float)).min() >= -1e-9
    Q = data.draw(pd_matrices(n))
    assert Q == Q.T and all(Q[:k, :k].det() > 0 for k in range(1, n + 1))


@settings(max_examples=5, deadline=None)
@given(nonlinear_ph_systems(), steps(min_value=sp.Rational(1, 4), max_denominator=4))
@pytest.mark.slow
def test_ddr_energy_balance_is_proved_symbolically_for_state_dependent_systems(system, h):
    """Paper eq. DT-pH_energybal for state-dependent J(x), R(x): the DDR residual vanishes
    identically (symbolic route), and at an exact rational point by direct substitution."""
    assert not system.is_linear
    model = phverify.discretize(system, "ddr", h)
    finding = energy_balance.check(SchemeContext(model, None, Box.around([], system.n), 0))
    assert finding.status is Status.PROVED and finding.details["method"] == "symbolic"
    point = ({x: sp.Rational(k + 1, 3) for k, x in enumerate(system.states)}
             | {u: sp.Rational(-1, 2) for u in model.inputs})
    residual = energy_balance.residual(model).xreplace(point)
    assert sp.nsimplify(residual) == 0


@given(system=linear_ph_systems(n=st.integers(1, 3)), h=steps(), scheme=SCHEMES)
def test_maps_not_made_from_the_matrices_are_compared_with_them(system, h, scheme):
    """A model whose symbolic step is not the matrices' (e.g. a scheme of one's own that builds both)
    fails the balance for the maps shown; the built-in schemes make their maps from their matrices
    (``maps_from_matrices``), so there the comparison is skipped and the exact proof stands."""
    model = discretize(system, scheme, h)
    assert model.maps_from_matrices
    assert energy_balance.check(context(model)).status is Status.PROVED
    shifted = model.next_state + sp.Matrix([1] + [0] * (model.n - 1)) * model.states[0]
    own = dataclasses.replace(model, next_state=shifted)     # a copy passes its maps: compared like one's own
    assert not own.maps_from_matrices
    finding = energy_balance.check(context(own))
    assert finding.status is Status.FAILED and "next_state differs" in finding.evidence
    altered = dataclasses.replace(model, dissipation=model.dissipation + model.states[0] ** 2)
    finding = energy_balance.check(context(altered))
    assert finding.status is Status.FAILED and "dissipation differs" in finding.evidence


@given(system=linear_ph_systems(), h=steps(), scheme=SCHEMES)
@settings(max_examples=30, deadline=None)
def test_step_coordinates_are_the_models_maps(system, h, scheme):
    """The sparse step coordinates the balance is proved in are the model's dense maps written in
    v = (w, u): [A Bd] S = Xn, [Cy Dy] S = Y and S^T W S = D with S = [[X], [0, I]] (sympy's products),
    and the proof in them agrees with the proof on the dense matrices."""
    model = discretize(system, scheme, h)
    L, C, n, m = model.linear, model.linear.step, model.n, model.m
    S = sp.Matrix.vstack(C.X, sp.Matrix.hstack(sp.zeros(m, n), sp.eye(m)))
    assert sp.Matrix.hstack(L.A, L.Bd) * S == C.Xn
    assert sp.Matrix.hstack(L.Cy, L.Dy) * S == C.Y
    assert S.T * L.W * S == C.D
    dense = dataclasses.replace(model, linear=dataclasses.replace(L, step=None))
    assert energy_balance.check(context(model)).status is energy_balance.check(context(dense)).status is Status.PROVED


@given(system=linear_ph_systems(n=st.integers(2, 4)), h=steps(), scheme=SCHEMES,
       which=st.sampled_from(["A", "Cy", "W"]))
def test_dense_matrices_that_are_not_the_step_are_decided_on_the_dense_matrices(system, h, scheme, which):
    """A model whose dense A differs from its step coordinates (what the numerics solve is not what the
    coordinates say) is caught by the Freivalds check, and its balance is decided on the dense matrices:
    failed, with a counterexample whose residual the altered maps reproduce exactly."""
    model = discretize(system, scheme, h)
    assert model.linear.step_agrees
    M = getattr(model.linear, which)
    L = dataclasses.replace(model.linear, **{which: M + sp.ones(*M.shape)})
    from phverify.core.discrete import FROM_MATRICES, LAZY_MAPS  # the maps made from the altered matrices
    wrong = dataclasses.replace(model, linear=L, **{name: FROM_MATRICES for name in LAZY_MAPS})
    assert not L.step_agrees
    finding = energy_balance.check(context(wrong))
    assert finding.status is Status.FAILED
    ce = finding.details["counterexample"]
    x, u = sp.Matrix([sp.Rational(v) for v in ce["x"]]), sp.Matrix([sp.Rational(v) for v in ce["u"]])
    x_next = L.A * x + L.Bd * u
    supplied = h * (u.T * (L.Cy * x + L.Dy * u))[0, 0]
    dissipated = (sp.Matrix.vstack(x, u).T * L.W * sp.Matrix.vstack(x, u))[0, 0]
    assert system.hamiltonian(x_next) - system.hamiltonian(x) - supplied + dissipated == sp.Rational(ce["residual"])
