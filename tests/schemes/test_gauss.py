"""Gauss–Legendre collocation (phverify.schemes.gauss) against an independent construction written
here: the s-stage collocation equations K_i = A(x + h sum_j a_ij K_j) + B u solved directly in floats
with the Gauss nodes and weights from numpy's Legendre roots, the stage values X_i, and from them
x+, the collocated output B^T Q sum_i b_i X_i and the dissipation h sum_i b_i ||R^(1/2) Q X_i||^2.
s = 1 must give the implicit midpoint rule; the exact strict-dissipativity decision must agree
with a float eigenvalue computation of the Schur complement."""
import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from phverify import discretize
from phverify.certify.linear_decision import decide_model
from phverify.numeric.geometry import derive_manifold
from phverify.properties.energy_balance import quadratic_residual_matrix
from phverify.strategies import linear_ph_systems


def gauss_tableau(s: int):
    """Nodes c, weights b and a_ij = int_0^{c_i} l_j of the s-stage Gauss–Legendre method."""
    roots, weights = np.polynomial.legendre.leggauss(s)
    c, b = (roots + 1) / 2, weights / 2
    a = np.zeros((s, s))
    for j in range(s):
        others = [c[k] for k in range(s) if k != j]
        lj = np.poly1d(np.poly(others)) / np.prod([c[j] - ck for ck in others])
        integral = np.polyint(lj)
        a[:, j] = integral(c) - integral(0)
    return c, b, a


def collocation(system, h: float, s: int, x, u):
    """(x+, y, d) of one collocation step, solved directly."""
    J, R, Q, B = (np.array(M, dtype=float) for M in (system.J, system.R, system.Q, system.B))
    A = (J - R) @ Q
    n = A.shape[0]
    _, b, a = gauss_tableau(s)
    lhs = np.eye(s * n) - h * np.kron(a, A)
    rhs = np.tile(A @ x + B @ u, s)
    K = np.linalg.solve(lhs, rhs).reshape(s, n)
    X = x + h * a @ K
    x_next = x + h * b @ K
    y = B.T @ Q @ (b @ X)
    d = h * sum(b[i] * (Q @ X[i]) @ R @ (Q @ X[i]) for i in range(s))
    return x_next, y, d


def maps(model):
    L = model.linear
    return tuple(np.array(M, dtype=float) for M in (L.A, L.Bd, L.Cy, L.Dy, L.W))


@given(linear_ph_systems(n=st.integers(1, 4), m=st.integers(1, 2)), st.sampled_from([sp.Rational(1, 2), 1, 2]),
       st.integers(0, 10**6))
@settings(deadline=None, max_examples=20)
def test_gauss2_matches_the_collocation_equations_solved_directly(system, h, seed):
    model = discretize(system, "gauss2", h)
    A, Bd, Cy, Dy, W = maps(model)
    rng = np.random.default_rng(seed)
    x, u = rng.standard_normal(model.n), rng.standard_normal(model.m)
    x_next, y, d = collocation(system, float(h), 2, x, u)
    z = np.concatenate([x, u])
    np.testing.assert_allclose(A @ x + Bd @ u, x_next, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(Cy @ x + Dy @ u, y, rtol=1e-9, atol=1e-9)
    assert z @ W @ z == pytest.approx(d, rel=1e-9, abs=1e-9)
    assert quadratic_residual_matrix(model).is_zero_matrix        # the energy balance, exactly


@given(linear_ph_systems(n=st.integers(1, 4), m=st.integers(1, 2)), st.sampled_from([sp.Rational(1, 3), 1]))
@settings(deadline=None, max_examples=15)
def test_one_stage_collocation_is_the_midpoint_rule(system, h):
    model = discretize(system, "midpoint", h)
    A, Bd, Cy, Dy, W = maps(model)
    for x, u in ((np.eye(model.n)[0], np.zeros(model.m)), (np.linspace(-1, 1, model.n), np.ones(model.m))):
        x_next, y, d = collocation(system, float(h), 1, x, u)
        z = np.concatenate([x, u])
        np.testing.assert_allclose(A @ x + Bd @ u, x_next, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(Cy @ x + Dy @ u, y, rtol=1e-10, atol=1e-10)
        assert z @ W @ z == pytest.approx(d, rel=1e-10, abs=1e-10)


@given(linear_ph_systems(n=st.integers(1, 3), m=st.integers(1, 2), dissipative=True), st.sampled_from([1, 2]))
@settings(deadline=None, max_examples=15)
def test_the_exact_decision_agrees_with_a_float_schur_complement(system, h):
    """Independent: min_u d(x, u) = x^T S x with S = W_xx - W_xu W_uu^+ W_ux (numpy pinv); strict
    dissipativity w.r.t. M holds iff S is positive definite on M's normal space, i.e. ker S lies in M."""
    model = discretize(system, "gauss2", h)
    n = model.n
    W = np.array(model.linear.W, dtype=float)
    S = W[:n, :n] - W[:n, n:] @ np.linalg.pinv(W[n:, n:]) @ W[n:, :n]
    normal = derive_manifold(model).normal
    N = np.array(normal, dtype=float).reshape(-1, n)
    values, vectors = np.linalg.eigh((S + S.T) / 2)
    kernel = vectors[:, values < 1e-9 * max(1.0, np.abs(values).max())]
    holds = N.shape[0] == 0 or kernel.shape[1] == 0 or np.abs(N @ kernel).max() < 1e-7
    decision = decide_model(model, normal)
    assert decision.exact
    assert (decision.status == "proved") == holds, decision.evidence
    if decision.status == "failed" and decision.counterexample:
        xs, us = decision.counterexample
        z = sp.Matrix(list(xs) + list(us))
        assert (z.T * model.linear.W * z)[0] == 0                     # dissipates exactly nothing ...
        assert any(v != 0 for v in normal * sp.Matrix(xs))             # ... off M
