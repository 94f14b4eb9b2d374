"""The rank certificate of unreachability modulo a prime, against exact ranks over QQ computed
from the definition with sympy (independent of python-flint's modular arithmetic)."""
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import phverify
from phverify.core.modp import PRIME, UnluckyPrime, rank_lower_bound, reduce_mod_p
from phverify.examples import mass_spring_damper_chain
from phverify.ocp.reachability import KrylovModP, krylov_mod_p, unreachable_certificate
from phverify.ocp.transcription import UnreachableError, check_reachable

small = st.fractions(min_value=-3, max_value=3, max_denominator=4)


def exact_unreachable(A, Bd, x0, xN, N) -> bool:
    """r = x_N - A^N x_0 outside span[Bd, ..., A^(N-1) Bd], by sympy's rank over QQ."""
    from phverify.core.qq import to_exact
    K = sp.Matrix.hstack(*[A**k * Bd for k in range(N)])
    r = sp.Matrix([to_exact(v) for v in xN]) - A**N * sp.Matrix([to_exact(v) for v in x0])
    return K.row_join(r).rank() > K.rank()


@st.composite
def linear_systems(draw):
    n = draw(st.integers(2, 5))
    m = draw(st.integers(1, 2))
    A = sp.Matrix(n, n, [sp.Rational(v.numerator, v.denominator) for v in draw(st.lists(small, min_size=n * n,
                                                                                          max_size=n * n))])
    Bd = sp.Matrix(n, m, [sp.Rational(v.numerator, v.denominator) for v in draw(st.lists(small, min_size=n * m,
                                                                                           max_size=n * m))])
    x0 = draw(st.lists(st.integers(-2, 2), min_size=n, max_size=n))
    xN = draw(st.lists(st.integers(-2, 2), min_size=n, max_size=n))
    return A, Bd, x0, xN, draw(st.integers(1, n))


@settings(deadline=None)
@given(linear_systems())
def test_certificate_is_sound_and_decides_full_rank_cases(system):
    """Whenever the certificate claims unreachability, the exact ranks over QQ agree. When the Krylov
    columns have full rank Nm < n over QQ and r lies outside their span, it decides (a prime of 61
    bits divides the relevant minors only by a coincidence of probability ~ 1e-17 per draw)."""
    A, Bd, x0, xN, N = system
    claim = unreachable_certificate(KrylovModP(A, Bd), x0, xN, N)
    truth = exact_unreachable(A, Bd, x0, xN, N)
    if claim is not None:
        assert truth, claim
    K = sp.Matrix.hstack(*[A**k * Bd for k in range(N)])
    if truth and N * Bd.cols < A.rows and K.rank() == N * Bd.cols:
        assert claim is not None


def test_certificate_never_claims_a_reachable_target():
    """x_N = A^N x_0 + Bd u is reachable in one step (u = 1): no certificate, though N m < n."""
    A = sp.Matrix([[1, 1, 0], [0, 1, 1], [0, 0, 1]])
    Bd = sp.Matrix([0, 0, 1])
    x0 = [1, 0, 0]
    xN = list(A * sp.Matrix(x0) + Bd)
    assert unreachable_certificate(KrylovModP(A, Bd), x0, xN, 1) is None
    assert unreachable_certificate(KrylovModP(A, Bd), x0, [0, 0, 0], 1) is not None


def test_modular_rank_is_a_lower_bound_of_the_rational_rank():
    """rank_p <= rank over QQ; here the minor p * 1 - 0 vanishes mod p only."""
    M = sp.Matrix([[PRIME, 0], [0, 1]])
    assert M.rank() == 2
    assert rank_lower_bound(reduce_mod_p(M)) == 1


def test_a_denominator_divisible_by_the_prime_is_refused():
    with pytest.raises(UnluckyPrime):
        reduce_mod_p(sp.Matrix([[sp.Rational(1, PRIME)]]))
    assert krylov_mod_p(sp.Matrix([[sp.Rational(1, PRIME)]]), sp.Matrix([[1]])) is None
    assert krylov_mod_p(sp.Matrix([[sp.sqrt(2)]]), sp.Matrix([[1]])) is None


def test_check_reachable_names_the_certificate_on_a_chain():
    """A chain of 6 masses (n = 12) with one input: N = 5 < n steps cannot bring mass 1 back to rest
    with the others at rest (exact rank 6 of [K_5 | r]); the error names the certificate."""
    system = mass_spring_damper_chain(6, wall=True)
    model = phverify.discretize(system, "ddr", 1)
    x0 = [0.0] * system.n
    x0[0] = 1.0
    problem = phverify.TransitionProblem(x0=x0, xN=[0.0] * system.n, u_max=None, horizons=(5,))
    assert exact_unreachable(model.linear.A, model.linear.Bd, x0, problem.xN, 5)
    with pytest.raises(UnreachableError, match="modulo the prime"):
        check_reachable(model, problem, 5)


@settings(deadline=None)
@given(linear_systems())
def test_spanning_is_claimed_only_when_the_krylov_columns_span_the_state_space(system):
    """KrylovModP.spans (rank n modulo p) implies rank n over QQ, by sympy's rank."""
    A, Bd, _, _, N = system
    K = sp.Matrix.hstack(*[A**k * Bd for k in range(N)])
    if KrylovModP(A, Bd).spans(N):
        assert K.rank() == A.rows
    elif K.rank() == A.rows:
        pytest.fail("full rank over QQ but not modulo a 61-bit prime: a coincidence of probability ~1e-17")


def test_a_reachability_verdict_is_computed_once_per_run(monkeypatch):
    """The sweep asks before solving and again when no start succeeded: the LP runs once."""
    import phverify.ocp.transcription as transcription
    from phverify.core.cache import RUN_CACHE
    calls = []
    real = transcription.reachable
    monkeypatch.setattr(transcription, "reachable", lambda *a: calls.append(a) or real(*a))
    RUN_CACHE.clear()
    system = mass_spring_damper_chain(3, wall=True)
    model = phverify.discretize(system, "ddr", 1)
    x0 = [0.0] * system.n
    x0[0] = 1.0
    problem = phverify.TransitionProblem(x0=x0, xN=[0.0] * system.n, u_max=1e-3, horizons=(8,))
    for _ in range(2):
        with pytest.raises(UnreachableError, match="cannot be reached"):
            check_reachable(model, problem, 8)
    assert len(calls) == 1


def test_an_exactly_reachable_target_stored_as_floats_is_not_certified_unreachable():
    """x_N = A(A x_0 + Bd/2) + Bd/2 exactly (denominators 361): reachable in N = 2 steps, but its stored
    floats, read as decimals, lie off the 2-dimensional reachable set by ~1e-17. The float guard
    withdraws the certificate, so the solve (which succeeds) decides."""
    from phverify.ocp.linear_qp import solve_linear_ocp
    system = mass_spring_damper_chain(2, wall=True)
    model = phverify.discretize(system, "ddr", 1)
    L = model.linear
    x0 = sp.Matrix([1, 0, 0, 0])
    half = sp.Rational(1, 2)
    xN = L.A * (L.A * x0 + L.Bd * half) + L.Bd * half
    problem = phverify.TransitionProblem(x0=list(x0), xN=list(xN), u_max=None, horizons=(2,))
    assert exact_unreachable(L.A, L.Bd, problem.x0, problem.xN, 2)     # the stored decimals are off the set
    check_reachable(model, problem, 2)                                   # no UnreachableError
    assert solve_linear_ocp(model, problem, 2).success


def test_the_dimension_bound_uses_the_krylov_ranks_not_nm():
    """Two inputs on neighbouring momenta of a 6-mass chain (n = 12): the Krylov ranks grow by one per
    block after the first two, so rank K_4 <= 6 < N m = 8 and the certificate decides at N = 4 (where
    N m + 1 = 9 exceeds the rank of [K_4 | r]); sympy's exact ranks confirm."""
    system = mass_spring_damper_chain(6, wall=True)
    B = sp.zeros(system.n, 2)
    B[0, 0] = B[1, 1] = 1
    two = phverify.PHSystem.from_matrices(system.J, system.R, system.Q, B)
    model = phverify.discretize(two, "ddr", 1)
    A, Bd = model.linear.A, model.linear.Bd
    x0 = [0] * two.n
    x0[-1] = 1
    krylov = KrylovModP(A, Bd)
    K = sp.Matrix.hstack(*[A**k * Bd for k in range(4)])
    assert krylov.rank_bound(4) >= K.rank() and krylov.rank_bound(4) < 8
    claim = unreachable_certificate(krylov, x0, [0] * two.n, 4)
    assert claim is not None and exact_unreachable(A, Bd, x0, [0] * two.n, 4)


def test_tuple_bounds_keep_the_structured_qp_out_of_the_reachability_decision():
    """One bound per input is not a bound the structured QP takes: the pre-solve decision asks the LP."""
    from types import SimpleNamespace

    from phverify.properties.turnpike import _structured_qp_reaches
    system = mass_spring_damper_chain(10, wall=True)
    model = phverify.discretize(system, "ddr", 1)
    x0 = [0.0] * system.n
    x0[0] = 1.0
    problem = phverify.TransitionProblem(x0=x0, xN=[0.0] * system.n, u_max=(0.05,), horizons=(40,))
    assert _structured_qp_reaches(SimpleNamespace(model=model, problem=problem, timeout=None), 40) is False


def test_theorem_15_legs_are_not_solved_where_the_certificate_rules_them_out(monkeypatch):
    """The two-input 6-mass chain reaches at most 8 < 12 dimensions in ceil(n/m) = 6 steps: the legs
    x_0 -> 0 and 0 -> x_N are not solved at k = 6 (the certificate proves the first unreachable), and
    the bound comes from a longer k."""
    from phverify.core.region import Box
    from phverify.properties import turnpike
    from phverify.properties.spec import SchemeContext
    system = mass_spring_damper_chain(6, wall=True)
    B = sp.zeros(system.n, 2)
    B[0, 0] = B[1, 1] = 1
    two = phverify.PHSystem.from_matrices(system.J, system.R, system.Q, B)
    model = phverify.discretize(two, "ddr", 1)
    x0 = (0,) * (two.n - 1) + (1,)
    problem = phverify.TransitionProblem(x0=x0, xN=(0,) * two.n, u_max=None, horizons=(24,))
    ctx = SchemeContext(model, problem, Box.around([problem.x0, problem.xN], two.n), 0)
    solved = []
    real = turnpike.best_of
    monkeypatch.setattr(turnpike, "best_of", lambda ocp, *a, **k: solved.append(ocp.N) or real(ocp, *a, **k))
    assert turnpike._leg_unreachable(ctx, problem.x0, [0] * two.n, 6)
    bound = turnpike.theorem_15_bound(ctx)
    assert 6 not in solved and solved and bound is not None and bound.k1 >= 12


@settings(max_examples=20, deadline=None)
@given(st.integers(2, 6), st.sampled_from(["ddr", "midpoint"]), st.integers(1, 2), st.sampled_from([1, 2]))
def test_the_step_route_gives_the_dense_routes_krylov_data(masses, scheme, inputs, h):
    """KrylovModP.from_step (no dense exact A): A and Bd modulo p, and the exact ranks of the first
    blocks from the sparse T^j K_j, equal those of the dense exact matrices, checked with sympy's rank."""
    system = mass_spring_damper_chain(masses, wall=True)
    B = sp.zeros(system.n, inputs)
    for j in range(inputs):
        B[j, j] = 1
    model = phverify.discretize(phverify.PHSystem.from_matrices(system.J, system.R, system.Q, B), scheme, h)
    L = model.linear
    dense = KrylovModP(L.A, L.Bd)
    step = KrylovModP.from_step(L, dense.float_A, dense.float_Bd)
    assert step.A == dense.A and step.blocks[0] == dense.blocks[0]
    for j in range(1, 5):
        K = sp.Matrix.hstack(*[L.A**k * L.Bd for k in range(j)])
        assert step.rank_bound(j) == dense.rank_bound(j) == min(system.n, K.rank())


def test_a_turnpike_beyond_the_qp_memory_budget_is_inconclusive_at_once(monkeypatch):
    """A linear model whose banded KKT matrix at the largest horizon exceeds BAND_BUDGET is not
    solved (the band is dense in n: n = 1000 needs 15 GiB at N = 160): the turnpike is inconclusive,
    names the memory it would need, and no OCP is built."""
    import phverify.ocp.linear_qp as linear_qp
    from phverify.ocp import transcription
    from phverify.run.case import load_case
    monkeypatch.setattr(linear_qp, "BAND_BUDGET", 10_000)
    built = []
    monkeypatch.setattr(transcription.TransitionOCP, "__init__", lambda *a, **k: built.append(a))
    case = load_case("cases/msd_chain_5.py")
    finding = phverify.check(case, schemes=["ddr"], checks=["turnpike"]).finding("ddr", "turnpike")
    assert finding.status.value == "inconclusive" and "banded KKT matrix" in finding.evidence
    assert "GiB" in finding.details["not_solved"] and not built
    assert linear_qp.band_bytes(1000, 50, 160) > 15 * 2**30


def test_the_growth_fits_added_horizons_stay_within_the_qp_memory_budget(monkeypatch):
    """The doublings the growth fit adds stop below BAND_BUDGET (review: they bypassed the check)."""
    from types import SimpleNamespace

    import phverify.ocp.linear_qp as linear_qp
    from phverify.properties import turnpike
    model = phverify.discretize(mass_spring_damper_chain(3), "ddr", 1)
    ctx = SimpleNamespace(problem=SimpleNamespace(horizons=(10, 20)), extend_horizons=True, model=model)
    assert turnpike.planned_horizons(ctx, True)[0][-1] > 40          # unbounded: doublings are added
    monkeypatch.setattr(linear_qp, "BAND_BUDGET", linear_qp.band_bytes(model.n, model.m, 40))
    horizons, added = turnpike.planned_horizons(ctx, True)
    assert max(horizons) == 40 and added == [40]


@settings(deadline=None)
@given(st.integers(1, 5), st.integers(1, 5), st.integers(0, 5), st.data())
def test_exact_rank_is_sympys_rank(rows, cols, rank, data):
    """core.modp.exact_rank (full rank modulo p decides at once, else exact elimination) against sympy's
    rank, on products of random rational factors of a chosen rank (full and deficient)."""
    from phverify.core.modp import exact_rank
    rank = min(rank, rows, cols)
    entries = st.fractions(min_value=-3, max_value=3, max_denominator=7).map(lambda f: sp.Rational(f.numerator,
                                                                                              f.denominator))
    left = sp.Matrix(rows, rank, data.draw(st.lists(entries, min_size=rows * rank, max_size=rows * rank)))
    right = sp.Matrix(rank, cols, data.draw(st.lists(entries, min_size=rank * cols, max_size=rank * cols)))
    M = left * right if rank else sp.zeros(rows, cols)
    assert exact_rank(M) == M.rank()
