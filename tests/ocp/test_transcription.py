"""DT-OCP solutions against an independently built equality-constrained QP, the
energy-balance sum along optimal solutions, and Theorem 15's bound on random systems."""
import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from independent import numeric_maps, qp_optimum

import phverify
from phverify.core.findings import Status
from phverify.core.region import Box
from phverify.ocp.transcription import solve_ocp
from phverify.properties import assumption_8, energy_balance, manifold, steady_state, strict_dissipativity, turnpike
from phverify.properties.spec import SchemeContext
from phverify.strategies import linear_ph_systems


def example_1():
    return phverify.load_case("cases/paper_example_1.py")


@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
def test_unbounded_ocp_matches_independent_qp(scheme):
    case = example_1()
    N, h = 6, float(case.step)
    problem = phverify.TransitionProblem(x0=case.problem.x0, xN=case.problem.xN, u_max=None, horizons=(N,))
    model = phverify.discretize(case.system, scheme=scheme, step=case.step)
    # phverify's exact maps agree with the formulas used for the QP
    A, Bd, Cy, Dy, _ = numeric_maps(case.system, scheme, h)
    L = model.linear
    for mine, theirs in ((A, L.A), (Bd, L.Bd), (Cy, L.Cy), (Dy, L.Dy)):
        np.testing.assert_allclose(mine, np.array(theirs, dtype=float), atol=1e-12)
    cost, U = qp_optimum(case.system, scheme, h, problem.x0, problem.xN, N)
    sol = solve_ocp(model, problem, horizon=N)
    assert sol.success, sol.status
    assert sol.x.shape == (N + 1, 3) and sol.u.shape == (N, 1)
    assert sol.cost == pytest.approx(cost, abs=1e-6)
    np.testing.assert_allclose(sol.x[0], problem.x0, atol=1e-9)
    np.testing.assert_allclose(sol.x[-1], problem.xN, atol=1e-9)
    # the returned trajectory obeys the (independent) dynamics and the stated cost
    for k in range(N):
        np.testing.assert_allclose(sol.x[k + 1], A @ sol.x[k] + Bd @ sol.u[k], atol=1e-8)
    replay = sum(h * sol.u[k] @ (Cy @ sol.x[k] + Dy @ sol.u[k]) for k in range(N))
    assert replay == pytest.approx(sol.cost, abs=1e-8)


@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
def test_energy_balance_sum_at_optimal_solution(scheme):
    case = example_1()
    N = 6
    problem = phverify.TransitionProblem(x0=case.problem.x0, xN=case.problem.xN, u_max=None, horizons=(N,))
    model = phverify.discretize(case.system, scheme=scheme, step=case.step)
    sol = solve_ocp(model, problem, horizon=N)
    assert sol.success
    d = sp.lambdify([model.states, model.inputs], model.dissipation, "numpy")
    Q = np.array(case.system.Q, dtype=float)
    H = lambda x: 0.5 * x @ Q @ x
    h = float(case.step)
    _, _, Cy, Dy, _ = numeric_maps(case.system, scheme, h)
    supplied = sum(h * sol.u[k] @ (Cy @ sol.x[k] + Dy @ sol.u[k]) for k in range(N))
    dissipated = sum(float(d(sol.x[k], sol.u[k])) for k in range(N))
    assert supplied == pytest.approx(H(sol.x[-1]) - H(sol.x[0]) + dissipated, abs=1e-7)
    assert sol.cost == pytest.approx(H(sol.x[-1]) - H(sol.x[0]) + dissipated, abs=1e-7)


@settings(max_examples=5, deadline=None, suppress_health_check=list(HealthCheck))
@given(linear_ph_systems(n=st.integers(1, 3), m=st.integers(1, 2), dissipative=True),
       st.lists(st.integers(-2, 2), min_size=6, max_size=6))
def test_turnpike_sums_respect_theorem_15_bound(monkeypatch, system, ends):
    monkeypatch.setattr(strict_dissipativity, "SAMPLES", 2000)
    monkeypatch.setattr(strict_dissipativity, "HYPOTHESIS_POINTS", 10)
    n = system.n
    x0, xN = [v / 2 for v in ends[:n]], [v / 2 for v in ends[3:3 + n]]
    problem = phverify.TransitionProblem(x0=x0, xN=xN, u_max=None, horizons=(4, 8))
    model = phverify.discretize(system, scheme="ddr", step=1)
    ctx = SchemeContext(model, problem, Box.around([x0, xN], n), 0, timeout=10)
    for mod in (energy_balance, manifold, assumption_8, strict_dissipativity, steady_state, turnpike):
        f = mod.check(ctx)
        ctx.findings[f.name] = f
    tp = ctx.findings["turnpike"]
    assume(tp.status is not Status.INCONCLUSIVE)
    assume(tp.details["bound"] is not None)
    bound = tp.details["bound"]
    assert len(tp.details["horizons"]) == len(tp.details["sum_dist2"]) == len(tp.details["costs"]) == 2
    construction = tp.details["construction"]
    reach = construction["k1"] + construction["k2"]      # Theorem 15's C bounds horizons N >= k1 + k2
    for N, s in zip(tp.details["horizons"], tp.details["sum_dist2"]):
        if N < reach:
            continue
        assert s <= bound * (1 + 1e-6) + 1e-9, (N, s, bound, tp.details["construction"])


def test_turnpike_bound_not_applied_below_construction_length():
    """Theorem 15's C comes from a (k1 + k2)-step control and bounds only N >= k1 + k2 (regression)."""
    case = example_1()
    problem = phverify.TransitionProblem(x0=case.problem.x0, xN=case.problem.xN, u_max=None, horizons=(3, 4))
    model = phverify.discretize(case.system, scheme="ddr", step=case.step)
    ctx = SchemeContext(model, problem, Box.around([problem.x0, problem.xN], 3), 0)
    ctx.findings["manifold"] = manifold.check(ctx)
    ctx.findings["assumption_8"] = assumption_8.check(ctx)
    tp = turnpike.check(ctx)
    construction = tp.details["construction"]
    assert construction is not None
    # both horizons solve (the QP optimum is independent truth), yet neither is covered by C
    for N, cost in zip((3, 4), tp.details["costs"]):
        assert cost == pytest.approx(qp_optimum(case.system, "ddr", 1.0, problem.x0, problem.xN, N)[0], abs=1e-6)
    assert tp.status is not Status.FAILED, tp.evidence
    reach = construction["k1"] + construction["k2"]
    assert all(s <= tp.details["bound"] * (1 + 1e-6) for N, s in zip((3, 4), tp.details["sum_dist2"]) if N >= reach)


def test_python_api_contract():
    """docs/design.md (Python API): load_case -> .system .problem .step .expect; discretize;
    solve_ocp -> .x (N+1, n), .u (N, m), .cost, .status."""
    from pathlib import Path
    case = phverify.load_case(Path(__file__).resolve().parents[2] / "cases" / "paper_example_1.py")
    assert (case.system, case.problem, case.step, case.expect) is not None
    model = phverify.discretize(case.system, scheme="ddr", step=1.0)
    sol = phverify.solve_ocp(model, case.problem, horizon=12)
    assert sol.x.shape == (13, 3) and sol.u.shape == (12, 1)
    assert sol.success and sol.status in ("Solve_Succeeded", "linear_qp: optimal") and np.isfinite(sol.cost)
    assert np.allclose(sol.x[0], case.problem.x0) and np.allclose(sol.x[-1], case.problem.xN)
