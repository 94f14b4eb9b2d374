"""The sparse step-coordinate QP (phverify.ocp.step_qp) against independent truth:

- the banded structured QP of the same DT-OCP in x-coordinates (phverify.ocp.linear_qp, dense A
  and W: another formulation, another factorisation) on random pH systems, bounds inactive and
  active;
- an equality-constrained QP built here from the system's J, R, Q, B alone (the paper's formulas,
  not the scheme's StepCoordinates), solved by scipy's splu on its KKT matrix with a Tikhonov
  term and proximal-point refinement that removes it (tests/independent.py: sparse_qp_cost)."""
from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sps
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from independent import sparse_qp_cost

import phverify
from phverify import discretize
from phverify.core.errors import UnsupportedError
from phverify.core.model import TransitionProblem
from phverify.ocp import linear_qp, step_qp
from phverify.ocp.linear_qp import LinearQP
from phverify.ocp.step_qp import StepQP
from phverify.strategies import linear_ph_systems


def driven_chain(masses: int, stride: int = 1) -> phverify.PHSystem:
    """A damped chain of ``masses`` (spring 4, mass 1/4, damper 1 to ground) with a force on every
    ``stride``-th mass, declared from sparse integer matrices."""
    K = 4 * (2 * sps.eye(masses, dtype=int) - sps.eye(masses, k=1, dtype=int) - sps.eye(masses, k=-1, dtype=int))
    Z, eye = sps.csr_matrix((masses, masses), dtype=int), sps.eye(masses, dtype=int)
    forced = list(range(0, masses, stride))
    B = sps.csr_matrix((np.ones(len(forced), dtype=int), ([masses + i for i in forced], range(len(forced)))),
                       shape=(2 * masses, len(forced)))
    return phverify.PHSystem.from_matrices(sps.bmat([[Z, eye], [-eye, Z]]), sps.bmat([[Z, None], [None, eye]]),
                                           sps.bmat([[K, None], [None, 4 * eye]]), B)


def _problem(n, seed, u_max=None, horizons=(8,)):
    rng = np.random.default_rng(seed)
    return TransitionProblem(x0=tuple(rng.uniform(-1, 1, n)), xN=tuple(rng.uniform(-1, 1, n)), u_max=u_max,
                             horizons=horizons)


@settings(deadline=None)
@given(linear_ph_systems(n=st.integers(2, 4), m=st.integers(1, 2), dissipative=True),
       st.sampled_from(["ddr", "midpoint"]), st.integers(0, 10**6), st.sampled_from([None, 0.5, 2.0]))
def test_step_qp_matches_banded_qp(system, scheme, seed, u_max):
    """Same optimal cost as the banded x-coordinate QP, for every bound pattern (inactive or active)."""
    model = discretize(system, scheme=scheme, step=Fraction(1, 2))
    N = 2 * system.n + 2
    problem = _problem(system.n, seed, u_max, (N,))
    banded = LinearQP(model).solve(problem, N)
    assume(banded.success)
    sparse = StepQP(model).solve(problem, N)
    assert sparse.success, sparse.status
    assert abs(sparse.cost - banded.cost) <= 1e-7 * (1 + abs(banded.cost)), (sparse.cost, banded.cost)
    if u_max is not None:
        assert np.abs(sparse.u).max() <= u_max * (1 + 1e-8)
    A, Bd = (np.array(M, dtype=float) for M in (model.linear.A, model.linear.Bd))
    assert np.abs(sparse.x[1:] - sparse.x[:-1] @ A.T - sparse.u @ Bd.T).max() <= 1e-8 * (1 + np.abs(sparse.x).max())


@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
@pytest.mark.parametrize("masses, stride, N", [(6, 1, 12), (20, 1, 30), (20, 5, 30)])
def test_step_qp_against_the_paper_formulas(scheme, masses, stride, N):
    """A damped chain driven at every (or every fifth) mass: the cost agrees to 1e-9 with the
    reference built from J, R, Q, B and the scheme's formulas (tests/independent.py)."""
    system = driven_chain(masses, stride)
    model = discretize(system, scheme=scheme, step=Fraction(1, 2))
    problem = _problem(system.n, 3, None, (N,))
    sparse = StepQP(model).solve(problem, N)
    assert sparse.success, sparse.status
    reference = sparse_qp_cost(system, scheme, 0.5, problem.x0, problem.xN, N)
    assert abs(sparse.cost - reference) <= 1e-9 * (1 + abs(reference)), (sparse.cost, reference)


def test_state_bounds_are_refused_with_a_reason():
    model = discretize(driven_chain(2), scheme="ddr")
    problem = TransitionProblem(x0=(1, 0, 0, 0), xN=(0, 0, 0, 0), u_max=5, x_max=3, horizons=(10,))
    with pytest.raises(UnsupportedError, match="input bounds only"):
        StepQP(model).solve(problem, 10)


def test_large_models_go_to_the_step_qp_and_its_budget(monkeypatch):
    """Beyond EXACT_DENSE_MAX states the dispatch takes StepQP; its memory budget is the factorisation's,
    measured at FILL_TRIAL and extrapolated (a budget below that refuses with the estimate in the reason)."""
    from phverify.core import discrete
    system = driven_chain(6, stride=5)
    monkeypatch.setattr(discrete, "EXACT_DENSE_MAX", 4)
    model = discretize(system, scheme="ddr")
    assert step_qp.uses_step_coordinates(model)
    assert isinstance(linear_qp.structured_solver(model), StepQP)
    solver = linear_qp.structured_solver(model)
    assert solver.factor_bytes(40) > solver.factor_bytes(20) > 0
    monkeypatch.setattr(step_qp, "FACTOR_BUDGET", solver.factor_bytes(20))
    assert linear_qp.beyond_budget(model, 20) is None
    why = linear_qp.beyond_budget(model, 40)
    assert why is not None and "sparse step-coordinate QP" in why
    problem = TransitionProblem(x0=(1,) + (0,) * 11, xN=(0,) * 12, u_max=5, x_max=3, horizons=(10,))
    assert "input bounds only" in linear_qp.beyond_budget(model, 10, problem)


@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
def test_the_turnpike_through_the_step_route_decides_like_the_dense_route(monkeypatch, scheme):
    """msd_chain_5 (n = 9) with the step route forced (EXACT_DENSE_MAX = 4: StepQP, no LP, no IPOPT
    fallback): the same turnpike status and rule, the same optimal costs and sums of dist^2."""
    from phverify.core import discrete
    from phverify.run.case import load_case
    case = load_case("cases/msd_chain_5.py")
    dense = phverify.check(case, schemes=[scheme], checks=["turnpike"]).finding(scheme, "turnpike")
    monkeypatch.setattr(discrete, "EXACT_DENSE_MAX", 4)
    solves = []
    original = StepQP.solve
    monkeypatch.setattr(StepQP, "solve", lambda self, *a, **k: solves.append(a[1]) or original(self, *a, **k))
    stepped = phverify.check(load_case("cases/msd_chain_5.py"), schemes=[scheme],
                             checks=["turnpike"]).finding(scheme, "turnpike")
    assert solves and set(solves) >= {r.N for r in stepped.payload.results}
    assert (stepped.status, stepped.details["rule"]) == (dense.status, dense.details["rule"])
    for a, b in zip(dense.payload.results, stepped.payload.results, strict=True):
        assert a.N == b.N and a.best.success == b.best.success
        assert abs(a.best.cost - b.best.cost) <= 1e-7 * (1 + abs(a.best.cost)), (a.N, a.best.cost, b.best.cost)
        assert abs(a.sum_dist2 - b.sum_dist2) <= 1e-6 * (1 + a.sum_dist2), (a.N, a.sum_dist2, b.sum_dist2)


@pytest.mark.parametrize("J, R, B, Q, scheme", [
    ([[0, 1, 0], [-1, 0, 0], [0, 0, 0]], [[4, 0, 4], [0, 0, 0], [4, 0, 4]], [[0, 1], [0, 0], [1, 1]],
     [[Fraction(1, 2), 0, 0], [0, Fraction(1, 2), 0], [0, 0, 1]], "ddr"),
    ([[0, 0, 0], [0, 0, 1], [0, -1, 0]], [[1, 0, 1], [0, 0, 0], [1, 0, 1]], [[0, 1], [0, 0], [1, 0]],
     [[Fraction(1, 2), 0, 0], [0, Fraction(1, 2), 0], [0, 0, Fraction(1, 2)]], "midpoint")])
def test_a_useless_preconditioner_is_regularised(J, R, B, Q, scheme):
    """Two systems the thorough profile found (rank-1 R): without pivoting the tiny rho cancelled to an
    exactly singular factor (DDR) or to factors that made GMRES diverge (midpoint); the preconditioner's
    extra diagonal (StepQP._preconditioner) restores the banded QP's optimum."""
    model = discretize(phverify.PHSystem.from_matrices(J, R, Q, B), scheme=scheme, step=Fraction(1, 2))
    problem = _problem(3, 0, None, (8,))
    banded, sparse = LinearQP(model).solve(problem, 8), StepQP(model).solve(problem, 8)
    assert banded.success and sparse.success, (banded.status, sparse.status)
    assert abs(sparse.cost - banded.cost) <= 1e-7 * (1 + abs(banded.cost)), (sparse.cost, banded.cost)


@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
@pytest.mark.parametrize("N", [40, 80])
def test_an_ill_conditioned_transfer_takes_the_pivoted_second_pass(monkeypatch, scheme, N):
    """A chain of 20 masses driven at every tenth (n = 40, m = 2) moved from x_0 = e_1 / 2 to rest: the
    proximal steps' point is refused by the cost-error estimate (multipliers near 10^4), the second
    pass on the pivoted LU reaches the banded QP's optimum (its dense band LU pivots too) and the
    independent reference's."""
    system = driven_chain(20, stride=10)
    model = discretize(system, scheme=scheme)
    x0 = (0.5,) + (0.0,) * (system.n - 1)
    problem = TransitionProblem(x0=x0, xN=(0.0,) * system.n, horizons=(N,))
    pivoted = []
    original = StepQP.pivoted
    monkeypatch.setattr(StepQP, "pivoted", staticmethod(lambda K: pivoted.append(K.shape) or original(K)))
    sparse, banded = StepQP(model).solve(problem, N), LinearQP(model).solve(problem, N)
    assert pivoted, "the first pass alone settled: this system no longer tests the second"
    assert sparse.success and banded.success, (sparse.status, banded.status)
    assert abs(sparse.cost - banded.cost) <= 1e-9 * (1 + abs(banded.cost)), (sparse.cost, banded.cost)
    reference = sparse_qp_cost(system, scheme, 1, problem.x0, problem.xN, N)
    assert abs(sparse.cost - reference) <= 1e-9 * (1 + abs(reference)), (sparse.cost, reference)


def test_an_exactly_singular_pivoted_lu_falls_back_to_the_quasi_definite_factors(monkeypatch):
    """Where SuperLU finds the second pass's matrix exactly singular, the Newton steps keep the
    quasi-definite preconditioner (no exception: it would have sent a large model to a dense NLP)."""
    system = driven_chain(20, stride=10)
    model = discretize(system, scheme="ddr")
    problem = TransitionProblem(x0=(0.5,) + (0.0,) * (system.n - 1), xN=(0.0,) * system.n, horizons=(40,))

    def singular(K):
        raise np.linalg.LinAlgError("the sparse KKT matrix is singular (test)")
    monkeypatch.setattr(StepQP, "pivoted", staticmethod(singular))
    solution = StepQP(model).solve(problem, 40)
    banded = LinearQP(model).solve(problem, 40)
    assert not solution.success or abs(solution.cost - banded.cost) <= 1e-7 * (1 + abs(banded.cost))


def test_a_diverging_interior_point_loop_is_not_a_success():
    """A bound that x_N cannot be reached under (a chain driven at every tenth mass with N m = n: the
    transfer's one input sequence is far outside |u| <= 10) ends the solve unsuccessful, not "optimal"."""
    system = driven_chain(20, stride=10)
    model = discretize(system, scheme="ddr")
    problem = TransitionProblem(x0=(0.5,) + (0.0,) * (system.n - 1), xN=(0.0,) * system.n, u_max=10,
                                horizons=(20,))
    solution = StepQP(model).solve(problem, 20)
    assert not solution.success and solution.status != "Solve_Succeeded"


@pytest.mark.parametrize("scheme, N, u_max, decided", [
    ("ddr", 40, 10, True), ("ddr", 40, 0.01, None), ("ddr", 40, 0.5, True), ("ddr", 20, 10, None),
    ("midpoint", 40, 10, True), ("midpoint", 40, 0.01, False), ("midpoint", 40, 0.5, False),
    ("midpoint", 20, 10, False), ("midpoint", 30, 10, None)])
def test_the_step_feasibility_lp_agrees_with_the_lp_on_the_dense_dynamics(scheme, N, u_max, decided):
    """StepQP.feasible (the LP in the sparse step coordinates) against transcription.reachable (the LP
    on x_{k+1} = A x_k + Bd u_k with the exact dense A, Bd: another formulation) on the chain of the
    ill-conditioned transfer: it never contradicts the dense LP, and decides where it did when this
    was written (``decided``; None: HiGHS's simplex is in numerical trouble on the step LP there and
    its interior-point "infeasible" is not taken, as it once called a reachable target infeasible)."""
    from phverify.ocp.transcription import reachable
    system = driven_chain(20, stride=10)
    model = discretize(system, scheme=scheme)
    problem = TransitionProblem(x0=(0.5,) + (0.0,) * (system.n - 1), xN=(0.0,) * system.n, u_max=u_max,
                                horizons=(N,))
    dense = reachable(np.array(model.linear.A, dtype=float), np.array(model.linear.Bd, dtype=float), problem, N)
    solver = StepQP(model)
    step = solver.feasible(problem, N)
    assert dense is not None
    assert step is None or step is dense, (step, dense)
    if decided is not None:
        assert step is decided is dense
    assert solver.infeasible(problem, N) is (step is False)     # the turnpike's question: the simplex alone


def test_the_fill_estimate_survives_a_singular_trial_horizon(monkeypatch):
    """A pivoted LU that SuperLU finds exactly singular at FILL_TRIAL (N m < n) does not break the
    memory budget: the estimate takes PIVOTED_FILL_RATIO times the quasi-definite fill."""
    def singular(K):
        raise np.linalg.LinAlgError("the sparse KKT matrix is singular (test)")
    model = discretize(driven_chain(6, stride=5), scheme="ddr")
    measured = StepQP(model).factor_bytes(40)
    monkeypatch.setattr(StepQP, "pivoted", staticmethod(singular))
    estimated = StepQP(model).factor_bytes(40)
    assert estimated > 0 and estimated >= 0.5 * measured
