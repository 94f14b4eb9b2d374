"""Public Hypothesis strategies for random port-Hamiltonian systems.

Every strategy is a composable Hypothesis value (``st.composite`` / ``st.builds``);
none draws from ``np.random``, so shrinking and ``derandomize`` work. Entries are
small integers and rationals, so exact sympy arithmetic on the drawn systems stays
fast, and every structural property holds *exactly*:

* ``skew_matrices(n)``: J = -J^T,
* ``psd_matrices(n, rank)``: R = G^T G with G of exact rank ``rank`` (0 .. n),
* ``pd_matrices(n)``: Q = G^T G + D with D diagonal positive, so Q > 0,
* ``linear_ph_systems()``: a :class:`phverify.PHSystem` built from the above,
* ``nonlinear_ph_systems()``: J(x) skew and R(x) PSD for every x by construction.

Sizes (``n``, ``m``, ``rank``) may be plain integers or strategies of integers.

Example::

    from hypothesis import given
    from phverify.strategies import linear_ph_systems, steps

    @given(linear_ph_systems(), steps())
    def test_something(system, h):
        ...
"""
from __future__ import annotations

from fractions import Fraction

import sympy as sp
from hypothesis import strategies as st
from hypothesis.strategies import SearchStrategy

from phverify.core.model import PHSystem

__all__ = ["small_rationals", "skew_matrices", "psd_matrices", "pd_matrices", "input_matrices", "hamiltonians",
           "linear_ph_systems", "states", "inputs", "steps"]

_DENOMINATORS = (1, 2, 3, 4)


def _size(draw, value) -> int:
    """``value`` if it is an int, else an int drawn from the strategy ``value``."""
    if isinstance(value, SearchStrategy):
        value = draw(value)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"size {value!r} must be a non-negative int or a strategy of them")
    return value


def small_rationals(bound=2) -> SearchStrategy:
    """Exact sympy rationals p/q in [-bound, bound] with q in {1, 2, 3, 4}."""
    return st.sampled_from(_DENOMINATORS).flatmap(
        lambda q: st.integers(-int(bound * q), int(bound * q)).map(lambda p: sp.Rational(p, q)))


@st.composite
def skew_matrices(draw, n) -> sp.Matrix:
    """An exact n x n skew-symmetric sympy matrix J (J^T = -J) with small rational entries."""
    n = _size(draw, n)
    J = sp.zeros(n, n)
    for i in range(n):
        for j in range(i + 1, n):
            J[i, j] = draw(small_rationals(2))
            J[j, i] = -J[i, j]
    return J


@st.composite
def _unit_upper(draw, n) -> sp.Matrix:
    """An n x n unit upper-triangular integer matrix (determinant 1)."""
    U = sp.eye(n)
    for i in range(n):
        for j in range(i + 1, n):
            U[i, j] = draw(st.integers(-2, 2))
    return U


@st.composite
def psd_matrices(draw, n, rank=None) -> sp.Matrix:
    """An exact n x n symmetric positive semidefinite sympy matrix R = G^T G of rank
    exactly ``rank`` (drawn from 0..n when None; 0 gives the zero matrix).

    G = D P U with U unit upper triangular (integers), P a selection of ``rank``
    rows of a permutation matrix and D a positive diagonal of small rationals, so
    rank G = rank and R is rational.
    """
    n = _size(draw, n)
    r = draw(st.integers(0, n)) if rank is None else _size(draw, rank)
    if r > n:
        raise ValueError(f"rank {r} exceeds the size {n}")
    if r == 0:
        return sp.zeros(n, n)
    U = draw(_unit_upper(n))
    rows = draw(st.permutations(range(n)))[:r]
    scales = [draw(st.sampled_from((sp.Integer(1), sp.Integer(2), sp.Rational(1, 2)))) for _ in range(r)]
    G = sp.Matrix.vstack(*[scales[k] * U.row(rows[k]) for k in range(r)])
    return G.T * G


@st.composite
def pd_matrices(draw, n) -> sp.Matrix:
    """An exact n x n symmetric positive definite sympy matrix Q = G^T G + D, with
    G^T G positive semidefinite (any rank) and D diagonal with entries in {1/2, 1, 2}."""
    n = _size(draw, n)
    base = draw(psd_matrices(n))
    shift = sp.diag(*[draw(st.sampled_from((sp.Rational(1, 2), sp.Integer(1), sp.Integer(2)))) for _ in range(n)])
    return base + shift


@st.composite
def input_matrices(draw, n, m) -> sp.Matrix:
    """An exact n x m sympy input matrix B of full column rank with small integer entries
    (m is capped at n: a pH system refuses dependent input columns)."""
    n = _size(draw, n)
    m = min(_size(draw, m), n)
    B = sp.Matrix(n, m, lambda i, j: draw(st.integers(-2, 2)))
    if B.rank() < m:   # make the top m x m block strictly diagonally dominant, hence invertible
        for j in range(m):
            B[j, j] += (2 * m + 1) * (1 if B[j, j] >= 0 else -1)
    return B


@st.composite
def linear_ph_systems(draw, n=st.integers(1, 4), m=st.integers(1, 2), dissipative=None) -> PHSystem:
    """A random linear pH system x' = (J - R) Q x + B u with exact rational J (skew),
    R (PSD, any rank), Q (PD) and B; states x1..xn.

    ``dissipative=True`` forces R != 0, ``False`` forces R = 0, ``None`` allows both.
    """
    n, m = _size(draw, n), _size(draw, m)
    if n < 1 or m < 1:
        raise ValueError("linear_ph_systems needs n >= 1 and m >= 1")
    if dissipative is None:
        rank = st.integers(0, n)
    elif dissipative:
        rank = st.integers(1, n)
    else:
        rank = st.just(0)
    xs = sp.symbols(f"x1:{n + 1}")
    return PHSystem(states=xs, J=draw(skew_matrices(n)), R=draw(psd_matrices(n, rank)), Q=draw(pd_matrices(n)),
                    B=draw(input_matrices(n, m)), name=f"random linear pH system (n={n}, m={m})")


@st.composite
def nonlinear_ph_systems(draw, n=st.integers(2, 3), m=st.just(1)) -> PHSystem:
    """A random pH system with state-dependent structure that holds exactly for every x:

    J(x) = J0 + a x_i^2 S (S = e_1 e_2^T - e_2 e_1^T, so J stays skew),
    R(x) = R0 + diag(b_1 x_{k_1}^2, ..., b_n x_{k_n}^2) with b_j >= 0 (so R stays PSD),
    with J0 skew, R0 PSD, Q PD and B constant (the paper's Section 4 setting).
    """
    n, m = _size(draw, n), _size(draw, m)
    if n < 2 or m < 1:
        raise ValueError("nonlinear_ph_systems needs n >= 2 and m >= 1")
    xs = sp.symbols(f"x1:{n + 1}")
    S = sp.zeros(n, n)
    S[0, 1], S[1, 0] = 1, -1
    a = draw(small_rationals(1))
    J = draw(skew_matrices(n)) + a * xs[draw(st.integers(0, n - 1))] ** 2 * S
    weights = [draw(st.sampled_from([sp.Rational(1, 2), 1]))] + \
        [draw(st.sampled_from([0, sp.Rational(1, 2), 1])) for _ in range(n - 1)]   # R(x) really depends on x
    R = draw(psd_matrices(n)) + sp.diag(*[w * xs[draw(st.integers(0, n - 1))] ** 2 for w in weights])
    return PHSystem(states=xs, J=J, R=R, Q=draw(pd_matrices(n)), B=draw(input_matrices(n, m)),
                    name=f"random nonlinear pH system (n={n}, m={m})")


@st.composite
def hamiltonians(draw, states, transcendental: bool = False) -> sp.Expr:
    """A random smooth Hamiltonian in ``states``: 1/2 x^T Q x (Q PD) plus quartic and mixed
    quartic terms with small non-negative rational weights, and with ``transcendental`` also
    terms c (1 - cos(l(x))) of a random linear form l (the shapes Definition 5's discrete
    gradients handle)."""
    n = len(states)
    x = sp.Matrix(states)
    H = (x.T * draw(pd_matrices(n)) * x)[0, 0] / 2
    for i in range(n):
        H += draw(st.sampled_from([0, sp.Rational(1, 4), sp.Rational(1, 2)])) * states[i] ** 4
        j = draw(st.integers(0, n - 1))
        H += draw(st.sampled_from([0, sp.Rational(1, 3)])) * states[i] ** 2 * states[j] ** 2
    if transcendental:
        coeffs = [draw(st.integers(-1, 1)) for _ in range(n)]
        if any(coeffs):
            weight = draw(st.sampled_from([sp.Rational(1, 2), 1]))
            H += weight * (1 - sp.cos(sum(c * s for c, s in zip(coeffs, states))))
    return sp.expand(H)


def _vector(length: int, bound, exact: bool) -> SearchStrategy:
    entries = small_rationals(bound)
    if not exact:
        entries = entries.map(float)
    return st.tuples(*[entries] * length)


def states(system: PHSystem, bound=3, exact: bool = True) -> SearchStrategy:
    """A state of ``system``: a tuple of n exact sympy Rationals (p/q, q <= 4) in
    [-bound, bound]; ``exact=False`` gives Python floats of the same values."""
    return _vector(system.n, bound, exact)


def inputs(system: PHSystem, bound=3, exact: bool = True) -> SearchStrategy:
    """An input of ``system``: a tuple of m exact sympy Rationals in [-bound, bound]
    (floats with ``exact=False``)."""
    return _vector(system.m, bound, exact)


def steps(min_value=Fraction(1, 10), max_value=Fraction(2), max_denominator: int = 10) -> SearchStrategy:
    """A positive step size h as an exact sympy Rational in [1/10, 2] with
    denominator <= ``max_denominator`` (defaults)."""
    if not Fraction(min_value) > 0:
        raise ValueError(f"min_value = {min_value!r} must be positive")
    return st.fractions(min_value=Fraction(min_value), max_value=Fraction(max_value),
                        max_denominator=max_denominator).map(lambda f: sp.Rational(f.numerator, f.denominator))
