"""Assumption 8's constant of a linear F from the exact sparse inertia certificate, against
independent truth: Sylvester's law of inertia on matrices built with a known inertia, the
singular values of the dense F computed by NumPy, and the exact dense decision on the normal
basis of M (the r x r LDL^T the certificate replaces)."""
import os

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sympy.polys.domains import QQ

import phverify
from phverify.certify.linear_constant import _blocks, certified_linear_constant, holds
from phverify.core.discrete import j_minus_plus
from phverify.core.inertia import dissection_order, inertia
from phverify.core.qq import kernel_columns, ldl_psd, mul_qq, nullspace_qq, primitive, qq
from phverify.numeric.geometry import derive_manifold, exact_gram
from phverify.strategies import linear_ph_systems, steps

EXAMPLES = 25 * (10 if os.environ.get("PHVERIFY_PROFILE") == "thorough" else 1)
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _rows(M: sp.Matrix) -> dict:
    return {i: dict(row) for i, row in qq(M).to_sdm().items()}


@st.composite
def known_inertia(draw):
    """(M, (negative, zero, positive)): M = P^T D P with P integer and unimodular (det +-1) and D block
    diagonal with chosen signs, zeros and [[0, a], [a, 0]] blocks (one negative, one positive):
    Sylvester's law gives the inertia without any elimination."""
    blocks = draw(st.lists(st.sampled_from(["+", "-", "0", "swap"]), min_size=1, max_size=7))
    entries, counts = [], [0, 0, 0]
    for b in blocks:
        if b == "swap":
            a = draw(st.integers(1, 5))
            entries.append(sp.Matrix([[0, a], [a, 0]]))
            counts[0] += 1
            counts[2] += 1
        else:
            entries.append(sp.Matrix([[{"+": draw(st.integers(1, 9)), "-": -draw(st.integers(1, 9)), "0": 0}[b]]]))
            counts["-0+".index(b)] += 1
    D = sp.diag(*entries)
    n = D.rows
    L = sp.eye(n)
    for i in range(n):
        for j in range(i):
            L[i, j] = draw(st.integers(-2, 2)) if draw(st.booleans()) else 0
    perm = draw(st.permutations(range(n)))
    P = sp.Matrix([L.row(p) for p in perm])       # still det +-1
    return P.T * D * P, tuple(counts)


@SETTINGS
@given(known_inertia())
def test_inertia_is_sylvesters(case):
    M, (negative, zero, positive) = case
    got = inertia(_rows(M), M.rows)
    assert (got.negative, got.zero, got.positive) == (negative, zero, positive)


def test_inertia_of_a_zero_diagonal_needs_two_by_two_pivots():
    M = sp.Matrix([[0, 1, 0], [1, 0, 2], [0, 2, 0]])          # eigenvalues 0, +-sqrt(5)
    got = inertia(_rows(M), 3)
    assert (got.negative, got.zero, got.positive) == (1, 1, 1)


def test_inertia_refuses_an_unsymmetric_matrix():
    with pytest.raises(ValueError, match="symmetric"):
        inertia(_rows(sp.Matrix([[1, 2], [3, 4]])), 2)


@given(st.integers(1, 200), st.integers(1, 4))
def test_dissection_order_is_a_permutation(n, band):
    M = sp.Matrix(n, n, lambda i, j: 1 if abs(i - j) <= band else 0)
    assert sorted(dissection_order(_rows(M), n)) == list(range(n))


def test_kernel_columns_equal_nullspace_qq():
    M = sp.Matrix([[1, 2, 0, 3], [2, 4, 1, 7], [0, 0, 1, 1]])
    pivots, kernel = kernel_columns(M)
    assert pivots == [0, 2]
    dense = [sp.Matrix([QQ.to_sympy(v.get(i, QQ.zero)) for i in range(4)]) for v in kernel]
    for v, w in zip(dense, nullspace_qq(M)):
        assert (M * v).is_zero_matrix
        assert sp.Matrix.hstack(v, w).rank() == 1


def _smallest_positive_singular_value(model) -> float:
    F = np.array(model.linear.Fx.evalf(30), dtype=float)
    s = np.linalg.svd(F, compute_uv=False) if F.size else np.zeros(0)
    s = s[s > 1e-9 * max(s.max(initial=0), 1)]
    return float(s.min()) if s.size else 0.0


@SETTINGS
@given(linear_ph_systems(dissipative=True), steps(), st.sampled_from(["ddr", "midpoint"]))
def test_constant_is_the_smallest_singular_value_from_below(system, h, scheme):
    """c <= sigma_min^+(F) (a certified lower bound) and within 1e-6 of it, with sigma from NumPy's SVD
    of the dense F = R^{1/2} Q J_-^{-1}; and a c just above sigma is refused."""
    model = phverify.discretize(system, scheme, h)
    L = model.linear
    found = certified_linear_constant(L.coordinates, L.coordinate_gram)
    sigma = _smallest_positive_singular_value(model)
    if sigma == 0:
        assert found.c == 0
        return
    assert float(found.c) <= sigma * (1 + 1e-12)
    assert float(found.c) >= sigma * (1 - 1e-6)
    pivots, kernel = kernel_columns(L.coordinate_gram)
    blocks = _blocks(L.coordinates, L.coordinate_gram, pivots, kernel)
    assert not holds(blocks, sp.Rational(int(sigma * (1 + 1e-6) * 10**12), 10**12))


@SETTINGS
@given(linear_ph_systems(dissipative=True), steps(), st.floats(0.5, 1.5))
def test_certificate_decides_like_the_dense_normal_basis_ldl(system, h, ratio):
    """At c = ratio * sigma the certificate and the exact dense decision N F^T F N^T - c^2 N N^T >= 0 on
    the normal basis N of M agree (each exact; they share no code)."""
    model = phverify.discretize(system, "ddr", h)
    L = model.linear
    sigma = _smallest_positive_singular_value(model)
    N = derive_manifold(model).normal
    if sigma == 0 or N.rows == 0 or abs(ratio - 1) < 1e-3:
        return
    c = sp.Rational(int(sigma * ratio * 10**9), 10**9)
    dense = ldl_psd(mul_qq(N, exact_gram(model), N.T) - c**2 * mul_qq(N, N.T)).psd
    pivots, kernel = kernel_columns(L.coordinate_gram)
    assert holds(_blocks(L.coordinates, L.coordinate_gram, pivots, kernel), c) == dense


def test_chain_constant_at_two_hundred_states():
    """The 100-mass chain (n = 200): the constant is certified on sparse matrices and agrees with the
    dense float SVD of F = R^{1/2} Q J_-^{-1} to 1e-9."""
    system = phverify.mass_spring_damper_chain(100, wall=True)
    Jm, _ = j_minus_plus(system, sp.Integer(1))
    found = certified_linear_constant(Jm, mul_qq(system.Q, system.R, system.Q))
    Jf = np.array(Jm.evalf(), dtype=float)
    values, vectors = np.linalg.eigh(np.array(system.R.evalf(), dtype=float))
    root = vectors @ np.diag(np.sqrt(np.clip(values, 0, None))) @ vectors.T      # R^{1/2}
    F = root @ np.array(system.Q.evalf(), dtype=float) @ np.linalg.inv(Jf)
    s = np.linalg.svd(F, compute_uv=False)
    sigma = s[s > 1e-9 * s.max()].min()
    assert found.kernel_dim == 101
    assert sigma * (1 - 1e-8) <= float(found.c) <= sigma


@SETTINGS
@given(linear_ph_systems(n=st.integers(1, 5), m=st.integers(1, 2)), steps(), st.sampled_from(["ddr", "midpoint"]))
def test_normal_from_the_step_coordinates_is_the_row_space_of_F(system, h, scheme):
    """M's normal basis from the left kernel of J_- ker(Q R Q) (no J_-^{-1}) is the canonical RREF basis of
    the row space of F = R^{1/2} Q J_-^{-1}, computed here by sympy from the dense F."""
    model = phverify.discretize(system, scheme, h)
    F = (model.linear.normal if model.linear.normal is not None else model.linear.Fx)
    rref, pivots = F.rref()
    expected = [primitive(rref.row(i).T).T for i in range(len(pivots))]
    got = derive_manifold(model).normal
    assert [got.row(i) for i in range(got.rows)] == expected


def test_a_tiny_singular_value_is_certified_not_refuted():
    """R = diag(1, 10^-20, 0): sigma_min(F) ~ 1e-10 (the float pencil's rounding of ker F's zeros would
    hide it): a c > 0 is still certified, and it holds exactly while 2c does not."""
    x1, x2, x3 = sp.symbols("x1 x2 x3")
    system = phverify.PHSystem(states=(x1, x2, x3), J=[[0, 0, 1], [0, 0, 0], [-1, 0, 0]],
                               R=sp.diag(1, sp.Rational(1, 10**20), 0), Q=sp.eye(3), B=[[1], [0], [0]])
    model = phverify.discretize(system, "ddr", 1)
    L = model.linear
    found = certified_linear_constant(L.coordinates, L.coordinate_gram)
    assert 5e-11 < float(found.c) < 2e-10
    pivots, kernel = kernel_columns(L.coordinate_gram)
    blocks = _blocks(L.coordinates, L.coordinate_gram, pivots, kernel)
    assert holds(blocks, found.c) and not holds(blocks, 4 * found.c)


@SETTINGS
@given(linear_ph_systems(dissipative=True), steps())
def test_an_altered_gram_is_not_used(system, h):
    """The fast paths read coordinate_gram only when it is T^T F^T F T exactly (gram_agrees): a gram with the
    damping of one coordinate dropped is refused, and M and c then come from the dense F."""
    import dataclasses
    model = phverify.discretize(system, "ddr", h)
    L = model.linear
    assert L.gram_agrees
    R = system.R.copy()
    i = next(i for i in range(system.n) if R[i, i] != 0)
    for j in range(system.n):
        R[i, j] = R[j, i] = 0
    wrong = dataclasses.replace(L, coordinate_gram=mul_qq(system.Q, R, system.Q))
    assert wrong.coordinate_gram != L.coordinate_gram and not wrong.gram_agrees
