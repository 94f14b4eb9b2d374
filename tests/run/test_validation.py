"""Structure validation: every valid drawn system passes exactly, every perturbed one
is refused with a StructureError that names the violated property; refusals at
construction name the problem."""
import pytest
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st

from phverify import DeclarationError, DimensionError, PHSystem, StructureError, UnsupportedError
from phverify.core.findings import Status
from phverify.core.region import Box
from phverify.run.validation import validate
from phverify.strategies import linear_ph_systems, psd_matrices

EPS = sp.Rational(1, 1000)


def rebuild(system, **changes):
    data = dict(states=system.states, J=system.J, R=system.R, Q=system.Q, B=system.B)
    data.update(changes)
    return PHSystem(**data)


def run(system):
    return validate(system, Box.around([], system.n), seed=0)


@given(linear_ph_systems())
def test_valid_systems_pass_exactly(system):
    findings = run(system)
    assert {f.name for f in findings} >= {"J_skew", "R_symmetric", "Q_symmetric", "Q_positive_definite",
                                          "R_positive_semidefinite"}
    assert all(f.status is Status.PROVED for f in findings), [(f.name, f.evidence) for f in findings]


@given(linear_ph_systems(n=st.integers(2, 4)))
def test_non_skew_J_is_refused(system):
    J = sp.Matrix(system.J)
    J[0, 1] += EPS
    with pytest.raises(StructureError, match="J is not skew-symmetric") as err:
        run(rebuild(system, J=J))
    assert "1/1000" in str(err.value)  # the residual J[0,1] + J[1,0] is reported


@given(linear_ph_systems(n=st.integers(1, 4)))
def test_nonzero_diagonal_of_J_is_refused(system):
    J = sp.Matrix(system.J)
    J[0, 0] = EPS
    with pytest.raises(StructureError, match="J is not skew-symmetric"):
        run(rebuild(system, J=J))


@given(linear_ph_systems(n=st.integers(2, 4)))
def test_asymmetric_R_is_refused(system):
    R = sp.Matrix(system.R)
    R[0, 1] += EPS
    with pytest.raises(StructureError, match="R is not symmetric"):
        run(rebuild(system, R=R))


@given(linear_ph_systems())
def test_negative_definite_R_is_refused(system):
    shift = system.R.trace() + 1   # > largest eigenvalue of R, so R - shift*I < 0
    with pytest.raises(StructureError, match="R is not positive semidefinite"):
        run(rebuild(system, R=system.R - shift * sp.eye(system.n)))


@given(linear_ph_systems(n=st.integers(2, 4)), st.data())
def test_indefinite_R_is_refused(system, data):
    """A singular PSD R (rank < n) minus (1/1000) I: v^T R v = -1/1000 for a unit
    kernel vector v, so R is no longer PSD (and may stay positive elsewhere)."""
    n = system.n
    R = data.draw(psd_matrices(n, st.integers(0, n - 1)))
    with pytest.raises(StructureError, match="R is not positive semidefinite") as err:
        run(rebuild(system, R=R - EPS * sp.eye(n)))
    assert "v^T R v" in str(err.value) or "negative coefficient" in str(err.value)


@given(linear_ph_systems(), st.data())
def test_singular_Q_is_refused(system, data):
    n = system.n
    Q = data.draw(psd_matrices(n, st.integers(0, n - 1)))
    with pytest.raises(StructureError, match="Q is not positive definite") as err:
        run(rebuild(system, Q=Q))
    assert "Q is singular" in str(err.value)


@given(linear_ph_systems())
def test_indefinite_Q_is_refused(system):
    """Q with its last diagonal entry replaced by -1: e_n^T Q e_n < 0, and for n >= 2
    e_1^T Q e_1 > 0, so Q is indefinite (det < 0 by the Schur complement)."""
    Q = sp.Matrix(system.Q)
    Q[-1, -1] = -1
    with pytest.raises(StructureError, match="Q is not positive definite") as err:
        run(rebuild(system, Q=Q))
    assert "indefinite or negative" in str(err.value)


@given(linear_ph_systems(n=st.integers(2, 4)))
def test_asymmetric_Q_is_refused(system):
    Q = sp.Matrix(system.Q)
    Q[0, 1] += EPS
    with pytest.raises(StructureError, match="Q is not symmetric"):
        run(rebuild(system, Q=Q))


# --- refusals at construction / declaration -------------------------------------------

x1, x2 = sp.symbols("x1 x2")
GOOD = dict(states=(x1, x2), J=[[0, 1], [-1, 0]], R=[[1, 0], [0, 0]], Q=[[1, 0], [0, 1]], B=[[1], [0]])


def declare(**changes):
    data = dict(GOOD)
    data.update(changes)
    return PHSystem(**data)


def test_good_declaration_is_accepted():
    assert all(f.status is Status.PROVED for f in run(declare()))


def test_flat_list_J_is_refused():
    with pytest.raises(DimensionError, match="J is a flat list of 4 entries, expected a 2x2 matrix"):
        declare(J=[0, 1, -1, 0])


def test_wrong_shape_B_is_refused():
    with pytest.raises(DimensionError, match="B has 3 rows, expected 2"):
        declare(B=[[1], [0], [0]])


def test_wrong_shape_J_is_refused():
    with pytest.raises(DimensionError, match=r"J is 2x3, expected 2x2"):
        declare(J=[[0, 1, 0], [-1, 0, 0]])


def test_string_entry_is_refused():
    with pytest.raises(DeclarationError, match=r"J\[0,1\] is a string"):
        declare(J=[[0, "1"], [-1, 0]])


def test_unknown_symbol_is_named():
    k = sp.Symbol("k_spring")
    system = declare(R=[[k, 0], [0, 0]])
    with pytest.raises(DeclarationError, match="k_spring") as err:
        run(system)
    assert "neither a state nor a param" in str(err.value)
    # giving it a value through params fixes it
    assert all(f.status is Status.PROVED for f in run(declare(R=[[k, 0], [0, 0]], params={k: 2})))


def test_state_dependent_Q_is_refused():
    system = declare(Q=[[1 + x1**2, 0], [0, 1]])
    with pytest.raises(StructureError, match="Q depends on the state"):
        run(system)


def test_state_dependent_B_is_refused():
    with pytest.raises(StructureError, match="B depends on the state"):
        run(declare(B=[[x2], [0]]))


def test_non_quadratic_H_is_a_general_hamiltonian():
    data = {k: v for k, v in GOOD.items() if k != "Q"}
    system = PHSystem(**data, H=x1**4 / 4 + x2**2 / 2)
    assert system.Q is None and not system.is_quadratic
    assert sp.expand(system.H - (system.states[0]**4 / 4 + system.states[1]**2 / 2)) == 0
    affine = PHSystem(**data, H=x1**2 / 2 + x2)
    assert affine.Q is None
    quadratic = PHSystem(**data, H=x1**2 + x1 * x2 + x2**2)
    assert quadratic.Q == sp.Matrix([[2, 1], [1, 2]])


def test_term_the_discrete_gradients_cannot_handle_is_unsupported():
    data = {k: v for k, v in GOOD.items() if k != "Q"}
    with pytest.raises(UnsupportedError, match="neither polynomial nor a function of one linear form"):
        run(PHSystem(**data, H=x1**2 * sp.cos(x2) + x2**2))


def test_quadratic_H_gives_its_hessian():
    data = {k: v for k, v in GOOD.items() if k != "Q"}
    system = PHSystem(**data, H=x1**2 + x1 * x2 + x2**2 / 2)
    assert system.Q == sp.Matrix([[2, 1], [1, 1]])


def test_both_or_neither_Q_and_H_is_refused():
    data = {k: v for k, v in GOOD.items() if k != "Q"}
    with pytest.raises(DeclarationError, match="exactly one of Q="):
        PHSystem(**data)
    with pytest.raises(DeclarationError, match="exactly one of Q="):
        PHSystem(**data, Q=[[1, 0], [0, 1]], H=x1**2 / 2 + x2**2 / 2)


# --- the exact linear algebra behind the proofs (phverify.core.qq) ----------------------

from phverify.core.qq import nullspace_qq, primitive, rowspace_qq  # noqa: E402
from phverify.strategies import small_rationals  # noqa: E402


@st.composite
def rational_matrices(draw):
    rows, cols = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    return sp.Matrix(rows, cols, lambda i, j: draw(small_rationals(2)))


def is_primitive(v):
    ints = [int(c) for c in v if c.is_Integer]
    return len(ints) == len(v) and sp.gcd_list(ints) == 1 and next(c for c in v if c != 0) > 0


@given(rational_matrices())
def test_nullspace_qq_is_an_integer_basis_of_the_kernel(M):
    basis = nullspace_qq(M)
    assert len(basis) == M.cols - M.rank()
    for v in basis:
        assert (M * v).is_zero_matrix and is_primitive(v)
    if basis:
        assert sp.Matrix.hstack(*basis).rank() == len(basis)


@given(rational_matrices())
def test_rowspace_qq_spans_the_row_space(M):
    basis = rowspace_qq(M)
    assert len(basis) == M.rank()
    if basis:
        B = sp.Matrix.hstack(*basis).T
        assert B.rank() == M.rank() == sp.Matrix.vstack(B, M).rank()
        assert all(is_primitive(v) for v in basis)


def test_primitive_of_a_single_entry():
    """n = 1 systems produce one-entry vectors (e.g. the manifold normal of a scalar system)."""
    assert primitive(sp.Matrix([sp.Rational(-3, 2)])) == sp.Matrix([1])
    assert rowspace_qq(sp.Matrix([[sp.Rational(2, 3)]])) == [sp.Matrix([1])]
