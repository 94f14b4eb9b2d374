"""Verdicts you can trust (issue 8), each against independent truth:

* the turnpike verdict on random linear pH systems against sums of an independent KKT
  solve of the DT-OCP up to N = 320 (numpy, written here from the formulas of docs/design.md);
* nonlinear best-of-K optima against an independent multi-start CasADi transcription;
* the certified c of Example 2 against the paper's closed form;
* no false ``failed`` from round-off (C = 0) or from sympy's sign limits (radicands).
"""
import os

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from independent import flat_directions, numeric_maps, qp_matrices, qp_optimum

import phverify
from phverify.core.findings import Status
from phverify.core.region import Box
from phverify.ocp.transcription import ENGINES, UnreachableError
from phverify.properties import assumption_8, energy_balance, manifold, strict_dissipativity, turnpike
from phverify.properties.spec import SchemeContext
from phverify.properties.turnpike import optimum_is_unique
from phverify.strategies import linear_ph_systems

THOROUGH = os.environ.get("PHVERIFY_PROFILE") == "thorough"
HORIZONS = (10, 20, 40, 80, 160)


def analysed(model, problem, region=None, engine=None):
    """A scheme context with the checks the turnpike rule depends on already run (``engine``: the
    DT-OCP's NLP engine, None for the default)."""
    region = region or Box.around([problem.x0, problem.xN], model.n)
    ctx = SchemeContext(model, problem, region, 0)
    ctx.engine = engine
    for prop in (manifold, assumption_8):
        ctx.findings[prop.NAME] = prop.check(ctx)
    return ctx


def kkt_sums(system, scheme, h, x0, xN, horizons):
    """sum_{k<N} dist^2(x_k, M) along the independent KKT optimum, M = ker(R Q J_-^{-1})
    (ker R^{1/2} = ker R), computed with numpy only (see :func:`kkt_optima` for the costs)."""
    return [total for total, _, _ in kkt_optima(system, scheme, h, x0, xN, horizons)]


def kkt_optima(system, scheme, h, x0, xN, horizons):
    """Per horizon (sum_{k<N} dist^2(x_k, M) along the independent KKT optimum, its cost, whether that
    optimum is unique: the QP's Hessian positive definite on the kernel of the terminal constraint),
    numpy only."""
    A, Bd, *_ = numeric_maps(system, scheme, h)
    J, R, Q = (np.array(getattr(system, k), dtype=float) for k in "JRQ")
    n = len(x0)
    Jm = np.eye(n) - h / 2 * (J - R) @ Q
    F = R @ Q @ np.linalg.inv(Jm)
    _, s, Vt = np.linalg.svd(F)
    normal = Vt[: int(np.sum(s > 1e-10 * max(1, s.max())))]       # orthonormal rows spanning ran F^T
    out = []
    for N in horizons:
        cost, U, unique = qp_optimum(system, scheme, h, x0, xN, N, with_uniqueness=True)
        x, total = np.array(x0, float), 0.0
        for k in range(N):
            total += float(np.sum((normal @ x) ** 2))
            x = A @ x + Bd @ U[k * Bd.shape[1]:(k + 1) * Bd.shape[1]]
        out.append((total, cost, unique))
    return out


def truth(sums):
    """Independent judgement on the long horizons: bounded when the last doubling adds at most
    5 % (or a negligible amount), growing when it adds at least 30 % of the largest sum."""
    rise = sums[-1] - sums[-2]
    if rise <= 0.05 * abs(sums[-1]) + 1e-9:
        return "bounded"
    if rise >= 0.3 * abs(sums[-1]):
        return "growing"
    return "ambiguous"


@settings(max_examples=40 if THOROUGH else 6, deadline=None, suppress_health_check=list(HealthCheck))
@given(linear_ph_systems(n=st.integers(2, 6), m=st.integers(1, 2)), st.sampled_from([1, sp.Rational(1, 2),
                                                                                      sp.Rational(1, 5)]),
       st.sampled_from(["ddr", "midpoint"]), st.integers(0, 2**16))
@pytest.mark.slow
def test_turnpike_verdict_agrees_with_an_independent_long_horizon_qp(system, h, scheme, seed):
    rng = np.random.default_rng(seed)
    x0 = tuple(np.round(rng.uniform(-1, 1, system.n), 2))
    xN = tuple(np.round(rng.uniform(-1, 1, system.n), 2))
    problem = phverify.TransitionProblem(x0=x0, xN=xN, u_max=None, horizons=HORIZONS)
    model = phverify.discretize(system, scheme, h)
    try:
        for N in HORIZONS:
            phverify.ocp.transcription.check_reachable(model, problem, N)
        optima = kkt_optima(system, scheme, float(h), x0, xN, HORIZONS + (320,))
    except (UnreachableError, AssertionError, np.linalg.LinAlgError):
        assume(False)
    independent = [total for total, _, _ in optima]
    ctx = analysed(model, problem)
    finding = turnpike.check(ctx)
    # The optimal cost of the convex QP is unique: phverify's equals the independent KKT optimum's. The sum
    # of squared distances is the same at every optimum when that optimum is unique (the independent test)
    # or when phverify says the sum is constant on the optimal set (its claim, checked here); otherwise
    # (a rank-deficient R can leave the cost flat along the optimal set) the KKT optimum may be another
    # point of that set with another sum, and then phverify must not claim a single value.
    claimed = optimum_is_unique(model)
    for ours, bounds, cost, (theirs, their_cost, unique) in zip(
            finding.details["sum_dist2"], finding.details["sum_dist2_range"], finding.details["costs"], optima):
        assert cost == pytest.approx(their_cost, rel=1e-6, abs=1e-8)
        if unique or claimed:
            assert ours == pytest.approx(theirs, rel=1e-5, abs=1e-7), (unique, claimed)
        else:
            assert bounds is not None and bounds[0] < bounds[1], bounds
    assert not any("local minim" in note for note in finding.notes)   # a QP is solved globally
    a8 = ctx.findings["assumption_8"]
    if scheme == "ddr" and a8.status.holds:
        assert finding.status is not Status.FAILED, finding.evidence
    verdict = truth(independent)
    if finding.status is Status.PASSED:
        assert verdict != "growing", (finding.evidence, independent)
    if finding.status is Status.FAILED:
        assert verdict != "bounded", (finding.evidence, independent)
        assert finding.details["counterexample"] is not None


def test_an_optimal_set_on_which_the_sum_is_unbounded_is_reported_so():
    """A linear system with rank-1 R under the midpoint rule and no input bound (the thorough profile's
    example): the cost is flat along a direction d of the optimal set (independently: P d = 0, G d = 0
    for the QP in U), and along U* + t d the sum of squared distances grows like t^2, so it has no
    maximum there. phverify's maximisations cannot converge, and the report must say that instead of
    calling the optimum's own sum the largest."""
    x1, x2, x3, x4 = sp.symbols("x1 x2 x3 x4")
    v = sp.Matrix([1, -2, 1, 2])
    system = phverify.PHSystem(states=(x1, x2, x3, x4), J=[[0, 0, 0, 1], [0, 0, -2, 0], [0, 2, 0, -2], [-1, 0, 2, 0]],
                               R=v * v.T, B=[[-2, 0], [2, 2], [0, -2], [0, 0]],
                               Q=sp.diag(sp.Rational(1, 2), sp.Rational(1, 2), sp.Rational(1, 2), 2))
    x0, xN, N = (0.27, -0.46, -0.92, -0.97), (0.63, 0.83, 0.21, 0.46), 10
    cost, U, unique = qp_optimum(system, "midpoint", 1.0, x0, xN, N, with_uniqueness=True)
    assert not unique
    A, Bd, *_ = numeric_maps(system, "midpoint", 1.0)

    def trajectory_sum(U):    # sum_k dist^2(x_k, M), M = ker(R Q J_-^{-1}), numpy only
        J, R, Q = (np.array(getattr(system, k), dtype=float) for k in "JRQ")
        F = R @ Q @ np.linalg.inv(np.eye(4) - (J - R) @ Q / 2)
        _, s, Vt = np.linalg.svd(F)
        normal, x, total = Vt[: int(np.sum(s > 1e-10 * s.max()))], np.array(x0, float), 0.0
        for k in range(N):
            total += float(np.sum((normal @ x) ** 2))
            x = A @ x + Bd @ U[2 * k:2 * k + 2]
        return total

    P, q, G, g = qp_matrices(system, "midpoint", 1.0, x0, xN, N)
    moved = [U + 1e3 * d / np.linalg.norm(d) for d in flat_directions(P, G)]
    for V in moved:                                           # still optimal: same cost, same x_N
        assert 0.5 * V @ P @ V + q @ V == pytest.approx(cost, abs=1e-6) and np.allclose(G @ V, g, atol=1e-6)
    assert max(map(trajectory_sum, moved)) > 1e3 * trajectory_sum(U)   # the sum is unbounded on the optimal set
    problem = phverify.TransitionProblem(x0=x0, xN=xN, u_max=None, horizons=(N, 2 * N))
    finding = turnpike.check(analysed(phverify.discretize(system, "midpoint", 1), problem))
    assert finding.details["costs"][0] == pytest.approx(cost, rel=1e-6, abs=1e-8)
    assert finding.details["sum_dist2_maxima_converged"][0] == [0, 3]
    table = turnpike._table(finding.payload.results)
    assert "none of the 3 maximisations converged" in table and "largest found" not in table, table


def test_growth_rule_on_the_measured_sums():
    """The issue's measurements: flat sums are bounded, linearly growing ones grow."""
    horizons = (10, 20, 40, 80, 160, 320)
    flat = (0.61, 0.5, 0.47, 0.4525, 0.4455, 0.4531)
    linear = (30, 45, 80, 145, 259, 488)
    assert turnpike.growth_trend(horizons, flat, 1e-9).kind == "bounded"
    assert turnpike.growth_trend(horizons, linear, 1e-9).kind == "growing"
    logarithmic = tuple(np.log(horizons))
    assert turnpike.growth_trend(horizons, logarithmic, 1e-9).kind == "undecided"


def test_a_sum_of_round_off_against_C_equal_to_zero_passes():
    """x0 = 0 in M and C1 = Delta H (the construction rests at 0 and jumps), so C = 0 exactly
    up to round-off; the optimal sums are round-off too and must not fail the bound."""
    x1, x2 = sp.symbols("x1 x2")
    system = phverify.PHSystem(states=(x1, x2), J=[[0, 0], [0, 0]], R=[[4, 0], [0, 0]], Q=[[5, 0], [0, 1]],
                               B=[[1], [0]])
    problem = phverify.TransitionProblem(x0=(0, 0), xN=(-1, 0), u_max=None, horizons=HORIZONS)
    ctx = analysed(phverify.discretize(system, "ddr", 1), problem)
    finding = turnpike.check(ctx)
    assert finding.details["rule"] == "theorem-15-bound"
    assert abs(finding.details["bound"]) < 1e-9
    assert finding.status is Status.PASSED, finding.evidence


def test_radicand_that_sympy_cannot_sign_is_not_failed():
    """R(x) = diag(1 + (x1 - x2)^2, 0): G = sqrt(x1^2 - 2 x1 x2 + x2^2 + 1), positive everywhere."""
    x1, x2 = sp.symbols("x1 x2")
    system = phverify.PHSystem(states=(x1, x2), J=[[0, 1], [-1, 0]], R=[[x1**2 - 2 * x1 * x2 + x2**2 + 1, 0], [0, 0]],
                               Q=[[1, 0], [0, 1]], B=[[1], [0]])
    model = phverify.discretize(system, "ddr", 1)
    ctx = SchemeContext(model, None, Box((-2, -2), (2, 2)), 0)
    ctx.findings["manifold"] = manifold.check(ctx)
    finding = assumption_8.check(ctx)
    assert finding.status is not Status.FAILED, finding.evidence
    assert finding.details["C2"], finding.details["C2_reason"]


def test_a_failed_assumption_8_carries_a_witness():
    """A radicand that is negative somewhere in V: failed, with the point."""
    x1, x2 = sp.symbols("x1 x2")
    G = [[sp.sqrt(1 - x1**2 / 16), 0], [0, 0]]     # R = G^T G = diag(1 - x1^2/16, 0), PSD only for |x1| <= 4
    system = phverify.PHSystem(states=(x1, x2), J=[[0, 1], [-1, 0]], R=[[1 - x1**2 / 16, 0], [0, 0]],
                               Q=[[1, 0], [0, 1]], B=[[1], [0]], R_sqrt=G)
    model = phverify.discretize(system, "ddr", 1)
    smooth = assumption_8.is_c2(model, Box((-6, -1), (6, 1)), 0)
    assert smooth.verdict == "refuted"
    x = smooth.witness["x"]
    assert 1 - x[0] ** 2 / 16 < 0


def example_2(**problem):
    case = phverify.load_case("cases/paper_example_2.py")
    return case, phverify.discretize(case.system, "ddr", 1)


def test_certified_c_of_example_2_on_the_issue_box():
    """c = 2 sqrt(5) (4r + 1) / (16 r^2 + 8 r + 7) at the box's largest r = 4^2 + 2.5^2 = 22.25."""
    case, model = example_2()
    ctx = SchemeContext(model, case.problem, Box((-4, -2.5), (4, 2.5)), 0)
    ctx.findings["manifold"] = manifold.check(ctx)
    finding = assumption_8.check(ctx)
    r = 22.25
    exact = 2 * np.sqrt(5) * (4 * r + 1) / (16 * r**2 + 8 * r + 7)
    certified = finding.details["c_certified"]
    assert 0.9 * exact <= certified <= exact
    assert finding.details["c_sampled"] >= exact * (1 - 1e-9)     # sampling can only overestimate the minimum
    assert finding.status is Status.PROVED and "on V" in finding.evidence
    ctx.findings["energy_balance"] = energy_balance.check(ctx)
    ctx.findings["assumption_8"] = finding
    sd = strict_dissipativity.check(ctx)
    assert sd.status is Status.PROVED


# --- nonlinear optima against an independent multi-start ------------------------------

def independent_ddr_step(system, h):
    """DDR step written from docs/design.md in CasADi: x+ = J_-(x)^{-1} J_+(x) x + h B u,
    stage cost h u^T (B^T Q x_aut + h/2 B^T Q B u)."""
    n, m = system.n, system.m
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    subs = dict(zip(system.states, [x[i] for i in range(n)]))
    to_sx = lambda M: ca.vertcat(*[ca.horzcat(*[sp.lambdify(system.states, M[i, j], [{"sqrt": ca.sqrt}, "math"])(
        *[x[k] for k in range(n)]) for j in range(M.cols)]) for i in range(M.rows)])
    K = to_sx(system.J - system.R)
    Q = ca.DM(np.array(system.Q, dtype=float))
    B = ca.DM(np.array(system.B, dtype=float))
    Jm = ca.SX.eye(n) - h / 2 * ca.mtimes(K, Q)
    Jp = ca.SX.eye(n) + h / 2 * ca.mtimes(K, Q)
    x_aut = ca.solve(Jm, ca.mtimes(Jp, x))
    Y = ca.mtimes([B.T, Q, x_aut]) + h / 2 * ca.mtimes([B.T, Q, B, u])
    del subs
    return ca.Function("f", [x, u], [x_aut + h * ca.mtimes(B, u), h * ca.dot(u, Y)])


def independent_multistart(system, h, x0, xN, u_max, N, starts=5, seed=1):
    f = independent_ddr_step(system, h)
    n, m = system.n, system.m
    opti = ca.Opti()
    X, U = opti.variable(n, N + 1), opti.variable(m, N)
    cost = 0
    for k in range(N):
        nxt, stage = f(X[:, k], U[:, k])
        opti.subject_to(X[:, k + 1] == nxt)
        cost += stage
    opti.subject_to(X[:, 0] == x0)
    opti.subject_to(X[:, N] == xN)
    opti.subject_to(opti.bounded(-u_max, ca.vec(U), u_max))
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": 0}, {"print_level": 0, "sb": "yes", "tol": 1e-10})
    rng = np.random.default_rng(seed)
    best = np.inf
    for i in range(starts):
        if i == 0:
            opti.set_initial(X, np.zeros((n, N + 1)))
            opti.set_initial(U, np.zeros((m, N)))
        else:
            opti.set_initial(X, rng.uniform(-2, 2, (n, N + 1)))
            opti.set_initial(U, rng.uniform(-u_max, u_max, (m, N)))
        try:
            sol = opti.solve()
            best = min(best, float(sol.value(cost)))
        except RuntimeError:
            continue
    return best


x1, x2 = sp.symbols("x1 x2")
NONLINEAR = {
    "example 2, other ends": (dict(J=[[0, 1], [-1, 0]], R=[[(4 * (x1**2 + x2**2) + 1) ** 2 / 4, 0], [0, 0]],
                                   Q=[[2, 0], [0, 1]], B=[[1], [0]]), (1, -1), (-0.5, 0.5), 5),
    "state-dependent J": (dict(J=[[0, 1 + x1**2], [-(1 + x1**2), 0]], R=[[x2**2 + sp.Rational(1, 2), 0], [0, 0]],
                               Q=[[1, 0], [0, 1]], B=[[1], [0]]), (1, 1), (-0.5, 0.5), 3),
    "damping on the second state": (dict(J=[[0, 1], [-1, 0]], R=[[0, 0], [0, 1 + x1**2]], Q=[[1, 0], [0, 3]],
                                         B=[[0], [1]]), (0.5, -1), (1, 0.5), 10),
    "saturating damping": (dict(J=[[0, 2], [-2, 0]], R=[[1 + x1**2 + x2**2, 0], [0, 0]], Q=[[1, 0], [0, 1]],
                                B=[[1], [0]]), (-1, 1), (1, 0), 3),
}


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", sorted(NONLINEAR))
@pytest.mark.slow
def test_best_of_k_is_no_worse_than_an_independent_multistart(name, engine):
    data, x0, xN, u_max = NONLINEAR[name]
    system = phverify.PHSystem(states=(x1, x2), name=name, **data)
    horizons = (10, 20)
    problem = phverify.TransitionProblem(x0=x0, xN=xN, u_max=u_max, horizons=horizons)
    ctx = analysed(phverify.discretize(system, "ddr", 1), problem, engine=engine)
    finding = turnpike.check(ctx)
    assert {s["engine"] for s in finding.details["starts"]} == {engine}
    for N, cost, lower, gap, starts in zip(horizons, finding.details["costs"], finding.details["lower_bounds"],
                                           finding.details["gaps"], finding.details["starts"]):
        reference = independent_multistart(system, 1.0, x0, xN, u_max, N)
        assert cost <= reference + 1e-7 * (1 + abs(reference)), (N, cost, reference)
        assert gap == pytest.approx(cost - lower) and gap >= -1e-8
        assert starts["tried"] >= 6 and 1 <= starts["reached_best"] <= starts["converged"] <= starts["tried"]


@pytest.mark.slow
def test_example_2_optimum_rests_on_M_near_the_energy_lower_bound():
    """The issue's measurement: the best optimum jumps onto M = {2 x1 + x2 = 0}, rests, leaves;
    sum dist^2 is about 5 and the gap to J* >= Delta H + h||F(x0)||^2 shrinks with N."""
    case, model = example_2()
    problem = phverify.TransitionProblem(x0=(2, 1), xN=(1, 1), u_max=50, horizons=(10, 40, 160))
    ctx = analysed(model, problem)
    finding = turnpike.check(ctx)
    assert finding.status is Status.PASSED, finding.evidence
    assert all(4.9 < s < 5.1 for s in finding.details["sum_dist2"])
    gaps = finding.details["gaps"]
    assert all(g > 0 for g in gaps) and gaps[-1] < gaps[0] / 4
    reference = independent_multistart(case.system, 1.0, (2, 1), (1, 1), 50, 10)
    assert finding.details["costs"][0] <= reference + 1e-7
    assert np.abs(finding.payload.results[-1].best.x).max() < 3     # no excursion to |x1| ~ 50


def test_solve_ocp_reports_or_raises_when_ipopt_fails():
    case, model = example_2()
    problem = phverify.TransitionProblem(x0=(2, 1), xN=(1, 1), u_max=50, horizons=(10,))
    sol = phverify.solve_ocp(model, problem, horizon=10)
    assert sol.status == "Solve_Succeeded" and sol.success
    failed = phverify.solve_ocp(model, problem, horizon=10, timeout=1e-9)      # as the README says: check it
    assert not failed.success and "WallTime" in failed.status
    with pytest.raises(phverify.ocp.solution.OCPFailure) as info:
        phverify.solve_ocp(model, problem, horizon=10, timeout=1e-9, check=True)
    assert not info.value.solution.success and "timeout" in str(info.value)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.slow
def test_best_of_k_finds_the_period_two_optimum_of_a_rugged_system(engine):
    """The rank-1 tanh damping of `phverify bench --only trust` (local minima that oscillate with period
    2, found by few starts; the bench's independent 24-start solve beat phverify at N = 20 until the
    portfolio drew random starts in the box of the transfer's ends too; 3 of its 24 starts reach that
    optimum, so finding it stays a matter of enough starts in the right box): no worse than that
    independent solve (plain IPOPT on its own transcription, 24 seeded starts) at every horizon."""
    from phverify.bench import independent_multistart as bench_multistart
    from phverify.bench import trust_systems
    system, problem = trust_systems()[2]          # the bench row's own horizons, 5 ... 40
    model = phverify.discretize(system, "ddr", 1)
    finding = turnpike.check(analysed(model, problem, engine=engine))
    assert {s["engine"] for s in finding.details["starts"]} == {engine}
    for N, cost in zip(problem.horizons, finding.details["costs"]):
        reference = bench_multistart(model, problem, N)
        assert cost <= reference + 1e-7 * (1 + abs(reference)), (N, cost, reference)
