"""Beyond EXACT_DENSE_MAX states the linear DDR and midpoint rule keep no dense exact matrices: the
properties work in the sparse step coordinates and the numerics in floats from a sparse LU. Forced
here at small n (EXACT_DENSE_MAX = 0), that route must give what the dense exact route gives, and the
dense maps it makes on demand must be the paper's formulas, computed independently with sympy's
own inverse."""
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import phverify
import phverify.core.discrete as discrete
from phverify.core.cache import RUN_CACHE
from phverify.core.qq import rank_qq
from phverify.numeric.compile import float_maps
from phverify.run.case import Case
from phverify.schemes import discretize
from phverify.strategies import linear_ph_systems, steps


@pytest.fixture
def sparse_route(monkeypatch):
    """Every linear DDR / midpoint model on the step route (RUN_CACHE is keyed by identity, so the
    float maps of a model made on one route are never reused on the other)."""
    def use(sparse: bool):
        monkeypatch.setattr(discrete, "EXACT_DENSE_MAX", -1 if sparse else 10**9)
        RUN_CACHE.clear()
    return use


def paper_maps(system, h, scheme):
    """(A, Bd, Cy, Dy, W) from the formulas of Proposition 7 (DDR) and Section 3 (midpoint rule)."""
    n, B, Q, R = system.n, system.B, system.Q, system.R
    KQ = (system.J - R) * Q
    Jm, Jp = sp.eye(n) - h / 2 * KQ, sp.eye(n) + h / 2 * KQ
    inv = Jm.inv()
    QJi = Q * inv
    if scheme == "ddr":
        A = 2 * inv - sp.eye(n)
        P = sp.Matrix.hstack(QJi, sp.zeros(n, system.m))
        return A, h * B, B.T * Q * A, h / 2 * B.T * Q * B, h * P.T * R * P
    P = QJi * sp.Matrix.hstack(2 * sp.eye(n), h * B)
    Cy = B.T * QJi
    return inv * Jp, h * inv * B, Cy, h / 2 * Cy * B, h / 4 * P.T * R * P


@settings(max_examples=25)
@given(linear_ph_systems(n=st.integers(1, 4), m=st.integers(1, 2)), steps(), st.sampled_from(["ddr", "midpoint"]))
def test_the_maps_made_from_the_step_are_the_papers(system, h, scheme):
    model = discretize(system, scheme, sp.Rational(h))
    L = model.linear
    expected = paper_maps(system, sp.Rational(h), scheme)
    for name, M in zip(("A", "Bd", "Cy", "Dy", "W"), expected):
        assert (getattr(L, name) - M).applyfunc(sp.simplify).is_zero_matrix, name
    assert L.step_agrees


@settings(max_examples=15)
@given(linear_ph_systems(n=st.integers(2, 4), m=st.integers(1, 2)), steps(), st.sampled_from(["ddr", "midpoint"]))
def test_the_float_maps_from_the_sparse_lu_are_the_rounded_exact_maps(system, h, scheme):
    discrete.EXACT_DENSE_MAX, saved = -1, discrete.EXACT_DENSE_MAX
    try:
        model = discretize(system, scheme, sp.Rational(h))
        f = float_maps(model.linear)
        assert "sparse LU" in f.method
    finally:
        discrete.EXACT_DENSE_MAX = saved
    L = model.linear
    for name in ("A", "Bd", "Cy", "Dy", "W"):
        exact = np.array(getattr(L, name), dtype=float)
        assert np.allclose(getattr(f, name), exact, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(exact).max())), name
    if L.has_normal:
        assert np.allclose(f.Fx, np.array(L.Fx.evalf(), dtype=float), atol=1e-10)


def _check(system, problem, sparse_route, sparse):
    sparse_route(sparse)
    case = Case(path=Path("step_route.py"), system=system, problem=problem, step=sp.Rational(1, 2))
    return phverify.check(case, schemes=["ddr", "midpoint"], checks=["structure", "energy", "manifold",
                                                                        "dissipativity"])


def _span_rank(vectors):
    return rank_qq(sp.Matrix([[sp.Rational(v) for v in z["x"] + z["u"]] for z in vectors]).T) if vectors else 0


@pytest.mark.parametrize("seed", range(6))
def test_the_step_route_decides_as_the_dense_route(seed, sparse_route):
    """Random linear pH systems (one draw per seed): every finding's status, M, Assumption 8's c,
    the counterexample of Proposition 4 and Proposition 11's facts agree between the two routes."""
    system = _random_system(seed)
    n = system.n
    problem = phverify.TransitionProblem(x0=[1.0] + [0.0] * (n - 1), xN=[0.0] * n, u_max=5, horizons=(10,))
    dense, sparse = (_check(system, problem, sparse_route, s) for s in (False, True))
    for scheme in ("ddr", "midpoint"):
        for prop in ("invertibility", "energy_balance", "manifold", "assumption_8", "strict_dissipativity",
                     "steady_state"):
            a, b = dense.finding(scheme, prop), sparse.finding(scheme, prop)
            assert a.status == b.status, (scheme, prop, a.evidence, b.evidence)
        a, b = dense.finding(scheme, "manifold").details, sparse.finding(scheme, "manifold").details
        assert a["jacobian_rank"] == b["jacobian_rank"] and a["dimension"] == b["dimension"]
        x = sp.Matrix(sp.symbols(f"x1:{n + 1}"))       # the same M: each route's equations vanish on the other's basis
        for equations, basis in ((a["equations"], b["tangent_basis"]), (b["equations"], a["tangent_basis"])):
            for e in equations:
                for v in basis:
                    assert sp.sympify(e).subs(dict(zip(x, [sp.Rational(c) for c in v]))) == 0
        a, b = dense.finding(scheme, "assumption_8").details, sparse.finding(scheme, "assumption_8").details
        assert a.get("c") == b.get("c")
        a, b = dense.finding(scheme, "steady_state").details, sparse.finding(scheme, "steady_state").details
        for key in ("steady_state_dim", "zero_cost_dim", "M_opt_dim", "cost_equals_dissipation"):
            assert a[key] == b[key], key
        both = a["zero_cost_basis"] + b["zero_cost_basis"]
        assert _span_rank(both) == _span_rank(a["zero_cost_basis"]) == a["zero_cost_dim"]   # the same subspace
    a = dense.finding("midpoint", "strict_dissipativity").details.get("counterexample")
    b = sparse.finding("midpoint", "strict_dissipativity").details.get("counterexample")
    assert (a or {}).get("exact") == (b or {}).get("exact")


def _random_system(seed):
    """A sparse-ish random linear pH system with n = 2..5 from a seeded generator: integer skew J,
    R = G^T G of random rank, Q = diagonal plus a rank-one term, B of full column rank (one or two)."""
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 6)), int(rng.integers(1, 3))
    U = sp.Matrix(n, n, lambda i, j: int(rng.integers(-2, 3)) if j > i else 0)
    G = sp.Matrix(int(rng.integers(0, n + 1)), n, lambda i, j: int(rng.integers(-1, 2)))
    d = sp.Matrix(n, 1, lambda i, j: int(rng.integers(-1, 2)))
    Q = sp.diag(*[int(rng.integers(1, 4)) for _ in range(n)]) + d * d.T
    B = sp.Matrix(n, m, lambda i, j: 1 if i == j else (int(rng.integers(-1, 2)) if i >= m else 0))
    R = G.T * G if G.rows else sp.zeros(n, n)
    return phverify.PHSystem.from_matrices(U - U.T, R, Q, B)


def _unlucky(*_):
    raise discrete.UnluckyPrime("forced")


@settings(max_examples=20)
@given(linear_ph_systems(n=st.integers(8, 9), m=st.integers(1, 3)), steps(), st.sampled_from(["ddr", "midpoint"]),
       st.booleans())
def test_the_input_facts_decided_modulo_p_are_the_exact_ones(system, h, scheme, unlucky):
    """Whether the dissipation involves u and whether its u-block W_uu is definite, decided on the step
    route (modulo p first; with ``unlucky`` the prime is refused and the exact route decides), against
    W of the paper's formulas (sympy's own inverse) and sympy's rank."""
    discrete.EXACT_DENSE_MAX, saved = -1, discrete.EXACT_DENSE_MAX
    inverse, discrete.inverse_mod_p = discrete.inverse_mod_p, (_unlucky if unlucky else discrete.inverse_mod_p)
    try:
        L = discretize(system, scheme, sp.Rational(h)).linear
        involves, definite = L.dissipation_involves_input, L.input_block_is_definite()
        assert not L.made("W")          # n + m > 8: no dense W was shown, so the step route decided
    finally:
        discrete.EXACT_DENSE_MAX, discrete.inverse_mod_p = saved, inverse
    W = paper_maps(system, sp.Rational(h), scheme)[4]          # rational: sympy inverts a rational J_-
    n, m = system.n, system.m
    assert involves == (not W[:, n:].is_zero_matrix)
    assert definite == (W[n:, n:].rank() == m)
    if scheme == "ddr":
        assert not involves and not definite
