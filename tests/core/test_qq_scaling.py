"""The scalable exact linear algebra of phverify.core.qq against independent truth: sympy's
own Matrix routines (charpoly, det, inv, nullspace, rref, rank) on random rational matrices,
and exact witnesses re-evaluated in QQ."""
import numpy as np
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from phverify.core.qq import (
    charpoly_coefficients_psd,
    charpoly_psd,
    det_qq,
    first_nonpositive_leading_minor,
    inverse_det_qq,
    ldl_psd,
    mul_qq,
    nullspace_qq,
    primitive,
    quadratic_value_qq,
    rank_qq,
    rowspace_qq,
)
from phverify.numeric.compile import CompiledModel, batch

rationals = st.builds(sp.Rational, st.integers(-4, 4), st.integers(1, 3))


def matrices(rows, cols, elements=rationals):
    return st.lists(elements, min_size=rows * cols, max_size=rows * cols).map(lambda v: sp.Matrix(rows, cols, v))


@st.composite
def symmetric(draw, n=st.integers(1, 6)):
    n = draw(n)
    r = draw(st.integers(0, n))
    G = draw(matrices(r, n)) if r else sp.zeros(0, n)
    M = G.T * G if r else sp.zeros(n, n)
    if draw(st.booleans()):   # perturb: often indefinite
        i, j = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
        e = draw(rationals)
        M[i, j] += e
        if i != j:
            M[j, i] += e
    return M


@settings(max_examples=60)
@given(symmetric())
def test_ldl_agrees_with_the_characteristic_polynomial(M):
    result = ldl_psd(M)
    assert result.psd == charpoly_coefficients_psd(M)[0]
    assert charpoly_psd(M)[0] == result.psd
    if result.psd:
        assert result.rank == M.rank()
        assert result.positive_definite == (M.rank() == M.rows)
    else:
        assert quadratic_value_qq(M, result.witness) == (result.witness.T * M * result.witness)[0, 0] < 0


@settings(max_examples=40)
@given(symmetric())
def test_first_nonpositive_leading_minor_is_sylvester(M):
    expected = next(((k, M[:k, :k].det()) for k in range(1, M.rows + 1) if M[:k, :k].det() <= 0), None)
    assert first_nonpositive_leading_minor(M) == expected


@settings(max_examples=40)
@given(st.integers(1, 5).flatmap(lambda n: matrices(n, n, st.sampled_from([0, 0, 1, -2, sp.Rational(1, 3)]))))
def test_det_and_inverse(M):
    assert det_qq(M) == M.det()
    if M.det() != 0:
        inverse, det = inverse_det_qq(M)
        assert det == M.det() and inverse == M.inv()


@settings(max_examples=40)
@given(st.tuples(st.integers(1, 4), st.integers(1, 5)).flatmap(lambda s: matrices(*s)), st.data())
def test_kernels_rowspaces_ranks_and_products(M, data):
    assert rank_qq(M) == M.rank()
    basis = nullspace_qq(M)
    assert len(basis) == M.cols - M.rank() and all(M * v == sp.zeros(M.rows, 1) for v in basis)
    assert basis == [primitive(v) for v in M.nullspace()]     # sympy's canonical basis, scaled alike
    rref, pivots = M.rref()
    assert rowspace_qq(M) == [primitive(rref.row(i).T) for i in range(len(pivots))]
    B = data.draw(matrices(M.cols, 2))
    assert mul_qq(M, B) == M * B


def test_ldl_pivots_of_a_dense_spd_matrix_multiply_to_its_determinant():
    rng = np.random.default_rng(0)
    G = sp.Matrix(rng.integers(-2, 3, size=(40, 40)).tolist())
    M = G.T * G + sp.eye(40)
    result = ldl_psd(M)
    assert result.positive_definite
    assert sp.prod(result.pivots) == M.det()       # the pivots multiply to det M


def test_numpy_twins_match_casadi():
    from pathlib import Path

    import casadi as ca

    from phverify import discretize, load_case
    cases = Path(__file__).resolve().parents[2] / "cases"
    for name, scheme in (("paper_example_1.py", "midpoint"), ("paper_example_2.py", "ddr")):
        model = discretize(load_case(cases / name).system, scheme, 1)
        compiled = CompiledModel(model)
        rng = np.random.default_rng(1)
        X, U = rng.normal(size=(50, model.n)), rng.normal(size=(50, model.m))
        for fn, args in ((compiled.step, (X, U)), (compiled.stage_cost, (X, U)), (compiled.dissipation, (X, U)),
                         (compiled.F, (X,)), (compiled.H, (X,))):
            reference = np.array(fn.map(50)(*[ca.DM(a.T) for a in args])).T
            np.testing.assert_allclose(batch(fn, *args), reference, rtol=1e-12, atol=1e-12)


symbol_names = st.lists(st.sampled_from(["x1", "x2", "x10", "u", "u1", "q", "p1", "p10", "a", "B", "x_2"]),
                        min_size=1, max_size=6, unique=True)


@settings(max_examples=60)
@given(symbol_names, st.data())
def test_forms_are_the_canonical_sympy_expressions(names, data):
    """linear_forms / quadratic_form build their terms without Mul/Add flattening: the result must be
    the very expression sympy's own arithmetic builds (same structure, same hash)."""
    from phverify.core.qq import linear_forms, quadratic_form
    v = [sp.Symbol(s, real=True) for s in names]
    n = len(v)
    entries = st.one_of(rationals, st.sampled_from([sp.Integer(0), sp.Integer(1), sp.Integer(-1)]))
    W = data.draw(matrices(n, n, entries))
    naive = sp.expand((sp.Matrix([v]) * W * sp.Matrix(v))[0, 0])
    form = quadratic_form(W, v)
    assert form == naive and hash(form) == hash(naive) and sp.srepr(form) == sp.srepr(naive)
    M = data.draw(matrices(2, n, entries))
    forms = linear_forms(M, v)
    assert list(forms) == [sp.expand(e) for e in M * sp.Matrix(v)]


def test_float_conversion_is_correctly_rounded():
    from fractions import Fraction

    from phverify.numeric.compile import _np
    M = sp.Matrix([[sp.Rational(10**30 + 1, 3 * 10**29 + 7), sp.Rational(-2, 3)],
                   [sp.sqrt(3) * sp.Rational(5, 10**25 + 3), 0]])
    values = _np(M)
    assert values[0, 0] == float(Fraction(10**30 + 1, 3 * 10**29 + 7)) and values[0, 1] == -2 / 3
    # c sqrt(3): the rational and the irrational factor each rounded once, then their product
    assert abs(values[1, 0] - float(M[1, 0].evalf(40))) <= 4e-16 * abs(values[1, 0])
    # a product made over QQ is read off its internal representation: still correctly rounded
    P = mul_qq(sp.Matrix([[sp.Rational(10**30 + 1, 3 * 10**29 + 7)]]), sp.Matrix([[sp.Rational(7, 9)]]))
    assert _np(P)[0, 0] == float(Fraction(7 * (10**30 + 1), 9 * (3 * 10**29 + 7)))


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 4), st.integers(1, 2), st.sampled_from(["ddr", "midpoint"]), st.data())
def test_steady_states_and_the_constant_c_against_sympy(n, m, scheme, data):
    """Proposition 11's kernels (computed after multiplying by J_-) and Assumption 8's c (the
    sparse inertia certificate in the step coordinates x = J_- w) against sympy's nullspace and the
    singular values of F's matrix."""
    from phverify import discretize
    from phverify.core.region import Box
    from phverify.properties import steady_state
    from phverify.properties.assumption_8 import _linear_constant
    from phverify.properties.spec import SchemeContext
    from phverify.strategies import linear_ph_systems
    system = data.draw(linear_ph_systems(n=st.just(n), m=st.just(m)))
    model = discretize(system, scheme, sp.Rational(1, 2))
    L, m = model.linear, model.m
    finding = steady_state._linear(SchemeContext(model, None, Box.around([], n), 0))
    steady = sp.Matrix.hstack(L.A - sp.eye(n), L.Bd)
    assert finding.details["steady_state_dim"] == len(steady.nullspace())
    zero_cost = sp.Matrix.vstack(steady, L.W).nullspace()
    assert finding.details["zero_cost_dim"] == len(zero_cost)
    for b in finding.details["zero_cost_basis"]:
        z = sp.Matrix([sp.Rational(s) for s in b["x"] + b["u"]])
        assert steady * z == sp.zeros(n, 1) and L.W * z == sp.zeros(n + m, 1)
    constant = _linear_constant(model)
    F = np.array(L.Fx.evalf(30), dtype=float)
    singular = np.linalg.svd(F, compute_uv=False) if F.size else np.zeros(0)
    positive = singular[singular > 1e-9]
    if positive.size:
        assert constant.exact and 0 < constant.c <= positive.min() * (1 + 1e-9)
        assert constant.c >= positive.min() * (1 - 1e-6)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 10), st.sampled_from(["ddr", "midpoint"]), st.data())
def test_float_factor_without_the_sympy_matrix_is_the_same_rounding(n, scheme, data):
    """F's float matrix read off diag(row_scales) and the rational normal rows, before the sympy Fx is
    made, equals the rounding of the made sympy Fx entry by entry (the numerics do not change)."""
    import dataclasses

    from phverify import discretize
    from phverify.core.discrete import FROM_MATRICES
    from phverify.numeric.compile import _float_factor, _np
    from phverify.strategies import linear_ph_systems
    model = discretize(data.draw(linear_ph_systems(n=st.just(n))), scheme, sp.Rational(1, 3))
    lazy = dataclasses.replace(model.linear, Fx=FROM_MATRICES)    # small models make Fx to show F
    assert not lazy.Fx_made
    before = _float_factor(lazy)
    assert np.array_equal(before, _np(model.linear.Fx)) and not lazy.Fx_made
    assert lazy.Fx == model.linear.Fx and lazy.Fx_made


@settings(max_examples=60)
@given(matrices(3, 5), st.lists(st.integers(-3, 3), min_size=9, max_size=9))
def test_a_row_basis_is_recognised_as_echelon_and_gives_sympys_rank_and_kernel(M, mix):
    """rank_qq and nullspace_qq skip the elimination for a basis made by row_basis_qq (scaled RREF):
    same rank as sympy, and the same canonical kernel as the eliminated route, reached here through
    an invertible mix of the rows that is not in echelon form."""
    from phverify.core.qq import echelon_pivots, qq, row_basis_qq
    basis = row_basis_qq(M)
    assert rank_qq(basis) == M.rank()
    if basis.rows:
        assert echelon_pivots(qq(basis).to_sdm(), basis.rows) is not None
    r = basis.rows
    P = sp.Matrix(r, r, mix[: r * r]) + 10 * sp.eye(r) if r else sp.zeros(0, 0)   # strictly diagonally dominant
    mixed = P * basis if r else basis
    assert nullspace_qq(basis) == nullspace_qq(mixed)
    for v in nullspace_qq(basis):
        assert (M * v).is_zero_matrix
    assert len(nullspace_qq(basis)) == M.cols - M.rank()


def test_echelon_pivots_refuses_what_is_not_a_scaled_rref():
    from phverify.core.qq import echelon_pivots, qq
    for rows in ([[1, 2, 0], [1, 0, 3]],      # a second non-zero in the first leading column
                 [[0, 1, 0], [1, 0, 0]],      # leading columns decreasing
                 [[1, 0, 2], [0, 0, 0]]):     # a zero row
        M = sp.Matrix(rows)
        assert echelon_pivots(qq(M).to_sdm(), M.rows) is None
        assert rank_qq(M) == M.rank()
    M = sp.Matrix([[2, 0, 4], [0, -3, 1]])
    assert echelon_pivots(qq(M).to_sdm(), 2) == [0, 1]


names = st.sampled_from(["x1", "x2", "x10", "x100", "q_1", "p", "alpha", "X", "x_a", "dq", "Q2"])


@settings(max_examples=80)
@given(st.lists(names, min_size=1, max_size=8, unique=True),
       st.lists(st.builds(sp.Rational, st.integers(-300, 300), st.integers(1, 12)), min_size=8, max_size=8),
       st.booleans(), st.sampled_from([0, sp.Rational(-5, 3), 2]))
def test_sstr_fast_prints_what_sympy_prints(symbols, coefficients, real, constant):
    from phverify.core.qq import sstr_fast
    form = sp.Add(*[c * sp.Symbol(s, real=real) for c, s in zip(coefficients, symbols)]) + constant
    assert sstr_fast(form) == sp.sstr(form)


@settings(max_examples=40)
@given(matrices(3, 2))
def test_entry_strings_print_what_sympy_prints(M):
    from phverify.core.qq import entry_strings, mul_qq
    for A in (M, mul_qq(M, sp.eye(2)), nullspace_qq(M.T)[0] if nullspace_qq(M.T) else M):
        assert entry_strings(A) == [str(c) for c in A]


@settings(max_examples=30)
@given(matrices(4, 3), st.integers(0, 3))
def test_columns_and_block_diagonal_build_what_hstack_and_diag_build(M, m):
    from phverify.core.qq import block_diagonal, columns
    vectors = [M[:, j] for j in range(M.cols)]
    assert columns(vectors, 4) == sp.Matrix.hstack(*vectors)
    assert columns([], 4).shape == (4, 0)
    assert block_diagonal(M[:3, :3], m) == sp.diag(M[:3, :3], sp.zeros(m, m))


@settings(max_examples=60)
@given(st.integers(1, 6).flatmap(lambda n: st.tuples(st.just(n), st.integers(0, n))).flatmap(
    lambda nr: matrices(nr[1], nr[0]) if nr[1] else st.just(sp.zeros(0, nr[0]))))
def test_pivoted_ldl_reassembles_r_with_positive_pivots_on_the_largest_diagonal(G):
    """R = G^T G (PSD): sum_k d_k l_k l_k^T = R exactly, d_k > 0, as many terms as sympy's rank, and
    each pivot is the largest remaining diagonal entry (l_k is 1 there)."""
    from phverify.core.factor import pivoted_ldl
    R = G.T * G if G.rows else sp.zeros(G.cols, G.cols)
    D, L = pivoted_ldl(R)
    assert sum((d * l * l.T for d, l in zip(D, L)), sp.zeros(R.rows, R.rows)) == R
    assert all(d > 0 for d in D) and len(D) == R.rank()
    S = R
    for d, l in zip(D, L):
        k = max(range(S.rows), key=lambda i: S[i, i])
        assert d == S[k, k] and l[k] == 1
        S = S - d * l * l.T


def test_sstr_fast_defers_to_sympy_for_symbols_that_share_a_name():
    from phverify.core.qq import sstr_fast
    form = 2 * sp.Symbol("x") + 3 * sp.Symbol("x", positive=True)
    assert sstr_fast(form) == sp.sstr(form)


def test_a_lazy_linear_maps_prints_without_making_its_maps():
    import phverify
    from phverify.examples import mass_spring_damper_chain
    L = phverify.discretize(mass_spring_damper_chain(30), "midpoint", 1).linear   # n = 59 > 8: nothing shown
    text = repr(L)
    assert "to_be_made" in text and not L.made("A") and not L.made("W")


@settings(max_examples=40)
@given(matrices(3, 6))
def test_a_kernel_basis_read_as_rows_is_certified_independent(M):
    """kernel_matrix_qq's columns, as rows, have a column each where they alone are non-zero (their
    free column), so rank_qq takes their count, which is sympy's rank."""
    from phverify.core.qq import kernel_matrix_qq, own_columns, qq
    K = kernel_matrix_qq(M).T
    if K.rows:
        assert own_columns(qq(K).to_sdm(), K.rows)
    assert rank_qq(K) == K.rank() == M.cols - M.rank()
    assert not own_columns(qq(sp.Matrix([[1, 1], [1, 1]])).to_sdm(), 2)


def sparse_matrices(rows, cols):
    """Rational matrices with few non-zeros (a band plus a few scattered entries), as from a
    discretised PDE."""
    entries = st.dictionaries(st.tuples(st.integers(0, rows - 1), st.integers(0, cols - 1)),
                              rationals.filter(lambda v: v != 0), max_size=rows + cols)
    return entries.map(lambda d: sp.Matrix(rows, cols, lambda i, j: d.get((i, j), 0)))


@settings(max_examples=40)
@given(st.integers(1, 40).flatmap(lambda n: st.tuples(sparse_matrices(n, n), sparse_matrices(n, 3),
                                                       matrices(3, 2))))
def test_the_sparse_and_the_dense_product_are_sympys(factors):
    """mul_qq takes each product in sparse form where that is cheaper (the banded step matrices) and
    densely otherwise; either way the exact product is sympy's, for two and three factors."""
    A, B, C = factors
    assert mul_qq(A, B) == A * B
    assert mul_qq(A, B, C) == A * B * C
    assert mul_qq(C.T, B.T, A) == C.T * B.T * A


def test_a_banded_product_is_taken_sparsely_and_a_dense_one_densely():
    """The cost rule of mul_qq: a tridiagonal 200 x 200 times itself is sparse, two full 30 x 30 dense
    (so the rule does decide, both ways; the product itself is checked above)."""
    from phverify.core.qq import _sparse_is_cheaper, qq
    band = sp.Matrix(200, 200, lambda i, j: 2 if i == j else (-1 if abs(i - j) == 1 else 0))
    full = sp.Matrix(30, 30, lambda i, j: sp.Rational(i + 1, j + 2))
    assert _sparse_is_cheaper(qq(band), qq(band))
    assert not _sparse_is_cheaper(qq(full), qq(full))


@settings(max_examples=40)
@given(st.integers(1, 12).flatmap(lambda n: sparse_matrices(n, n + 2)))
def test_a_sparse_matrix_reduces_modulo_p_entry_by_entry(M):
    """reduce_mod_p reads only the non-zeros: every entry a/b is a b^{-1} mod p, every zero 0."""
    from phverify.core.modp import PRIME, reduce_mod_p
    reduced = reduce_mod_p(M)
    for i in range(M.rows):
        for j in range(M.cols):
            v = sp.Rational(M[i, j])
            assert int(reduced[i, j]) == v.p * pow(v.q, -1, PRIME) % PRIME


@settings(max_examples=30)
@given(st.integers(1, 8).flatmap(lambda n: sparse_matrices(n, n + 1)), st.data())
def test_scaled_rows_is_the_diagonal_times_the_matrix(M, data):
    """diag(scales) M for irrational scales (D^{1/2}), built from the non-zeros only."""
    from phverify.core.qq import scaled_rows
    scales = [sp.sqrt(data.draw(st.integers(0, 5))) for _ in range(M.rows)]
    assert scaled_rows(scales, M) == sp.diag(*scales) * M


@settings(max_examples=30)
@given(st.integers(1, 6).flatmap(lambda n: matrices(n, n)))
def test_the_inverse_modulo_p_is_the_reduced_rational_inverse(M):
    """inverse_mod_p(M) is sympy's M^{-1} reduced modulo p; a singular M is refused (UnluckyPrime: over
    QQ, det M = 0 makes every prime divide it)."""
    import pytest

    from phverify.core.modp import UnluckyPrime, inverse_mod_p, reduce_mod_p
    if M.det() == 0:
        with pytest.raises(UnluckyPrime):
            inverse_mod_p(M)
        return
    assert inverse_mod_p(M) == reduce_mod_p(M.inv())
