"""The scalable exact linear algebra of phverify.exact against independent truth: sympy's
own Matrix routines (charpoly, det, inv, nullspace, rref, rank) on random rational matrices,
and exact witnesses re-evaluated in QQ."""
import numpy as np
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from phverify.exact import (charpoly_coefficients_psd, charpoly_psd, det_qq, first_nonpositive_leading_minor,
                            inverse_det_qq, ldl_psd, mul_qq, nullspace_qq, primitive, quadratic_value_qq, rank_qq,
                            rowspace_qq)
from phverify.numeric import CompiledModel, batch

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
    from phverify import discretize, load_case
    from pathlib import Path
    import casadi as ca
    cases = Path(__file__).resolve().parent.parent / "cases"
    for name, scheme in (("paper_example_1.py", "midpoint"), ("paper_example_2.py", "ddr")):
        model = discretize(load_case(cases / name).system, scheme, 1)
        compiled = CompiledModel(model)
        rng = np.random.default_rng(1)
        X, U = rng.normal(size=(50, model.n)), rng.normal(size=(50, model.m))
        for fn, args in ((compiled.step, (X, U)), (compiled.stage_cost, (X, U)), (compiled.dissipation, (X, U)),
                         (compiled.F, (X,)), (compiled.H, (X,))):
            reference = np.array(fn.map(50)(*[ca.DM(a.T) for a in args])).T
            np.testing.assert_allclose(batch(fn, *args), reference, rtol=1e-12, atol=1e-12)
