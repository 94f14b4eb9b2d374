"""The structured linear DT-OCP solver (phverify.ocp.linear_qp) against independent truth:
IPOPT on the same problem (phverify.solve_ocp), and a dense KKT solve of the
equality-constrained QP with the active bounds fixed (numpy.linalg.solve on the full KKT
matrix built here from A, Bd, S, not from the solver's banded structure)."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from phverify import discretize, load_case
from phverify.core.errors import PHVerifyError
from phverify.core.model import TransitionProblem
from phverify.numeric.implicit import compile_model
from phverify.ocp.linear_qp import LinearQP, solve_linear_ocp
from phverify.ocp.transcription import OCPSolution, TransitionOCP
from phverify.strategies import linear_ph_systems

CASES = Path(__file__).resolve().parents[2] / "cases"


def solve_ocp(model, problem, N):
    """IPOPT on phverify's transcription (solver="ipopt": without the structured dispatch)."""
    sol = TransitionOCP(compile_model(model), problem, N, solver="ipopt").solve()
    assert sol.success, sol.status
    return sol


def dense_kkt(model, problem, N, fixed_u=None):
    """min sum z^T S z s.t. dynamics, ends, and u_{k,i} = value for (k, i) in fixed_u; dense KKT."""
    A = np.array(model.linear.A.evalf(), dtype=float)
    Bd = np.array(model.linear.Bd.evalf(), dtype=float)
    S = np.array(model.stage_cost_matrix().evalf(), dtype=float)
    n, m = Bd.shape
    nz = (N + 1) * n + N * m
    xi = lambda k: slice(k * n, (k + 1) * n)
    ui = lambda k: slice((N + 1) * n + k * m, (N + 1) * n + (k + 1) * m)
    H = np.zeros((nz, nz))
    for k in range(N):
        idx = np.r_[np.arange(nz)[xi(k)], np.arange(nz)[ui(k)]]
        H[np.ix_(idx, idx)] += 2 * S
    rows, rhs = [], []
    for k in range(N):
        C = np.zeros((n, nz))
        C[:, xi(k + 1)] = np.eye(n)
        C[:, xi(k)] = -A
        C[:, ui(k)] = -Bd
        rows.append(C)
        rhs.append(np.zeros(n))
    for k, v in ((0, problem.x0), (N, problem.xN)):
        C = np.zeros((n, nz))
        C[:, xi(k)] = np.eye(n)
        rows.append(C)
        rhs.append(np.asarray(v, dtype=float))
    for (k, i), value in (fixed_u or {}).items():
        C = np.zeros((1, nz))
        C[0, (N + 1) * n + k * m + i] = 1
        rows.append(C)
        rhs.append(np.array([value]))
    C = np.vstack(rows)
    b = np.concatenate(rhs)
    K = np.block([[H, C.T], [C, np.zeros((len(b), len(b)))]])
    sol = np.linalg.lstsq(K, np.concatenate([np.zeros(nz), b]), rcond=None)[0]
    w = sol[:nz]
    X = w[:(N + 1) * n].reshape(N + 1, n)
    U = w[(N + 1) * n:].reshape(N, m)
    Z = np.hstack([X[:-1], U])
    return X, U, float(np.einsum("ij,ij->", Z @ S, Z)), float(np.abs(C @ w - b).max())


@pytest.mark.parametrize("case", ["paper_example_1.py", "rlc_circuit.py"])
@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
@pytest.mark.slow
def test_matches_ipopt_and_dense_kkt_without_active_bounds(case, scheme):
    c = load_case(CASES / case)
    model = discretize(c.system, scheme, c.step)
    problem = dataclasses.replace(c.problem, u_max=None)
    for N in (3, 17):
        ours = solve_linear_ocp(model, problem, N)
        assert isinstance(ours, OCPSolution) and ours.success
        assert ours.x.shape == (N + 1, model.n) and ours.u.shape == (N, model.m)
        np.testing.assert_allclose(ours.x[0], problem.x0, atol=1e-12)
        np.testing.assert_allclose(ours.x[-1], problem.xN, atol=1e-12)
        _, _, cost, residual = dense_kkt(model, problem, N)
        assert residual < 1e-9
        assert ours.cost == pytest.approx(cost, rel=1e-9, abs=1e-10)
        ipopt = solve_ocp(model, problem, N)
        assert ours.cost == pytest.approx(ipopt.cost, rel=1e-7, abs=1e-9)


@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
@pytest.mark.parametrize("fraction", [0.9, 0.8])
def test_active_input_bounds_match_ipopt_and_active_set_kkt(scheme, fraction):
    c = load_case(CASES / "paper_example_1.py")
    model = discretize(c.system, scheme, c.step)
    N = 12
    free = solve_linear_ocp(model, dataclasses.replace(c.problem, u_max=None), N)
    bound = fraction * float(np.abs(free.u).max())
    problem = dataclasses.replace(c.problem, u_max=bound)
    ours = solve_linear_ocp(model, problem, N)
    assert ours.success, ours.status
    assert np.abs(ours.u).max() <= bound * (1 + 1e-12)
    active = {(k, i): float(np.sign(ours.u[k, i]) * bound) for k in range(N) for i in range(model.m)
              if abs(abs(ours.u[k, i]) - bound) <= 1e-7 * bound}
    assert active   # the bound is really active
    X, U, cost, residual = dense_kkt(model, problem, N, active)
    assert residual < 1e-9 and np.abs(U).max() <= bound * (1 + 1e-9)
    assert ours.cost == pytest.approx(cost, rel=1e-8)
    ipopt = solve_ocp(model, problem, N)
    # IPOPT relaxes bounds by 1e-8 (bound_relax_factor), so its optimum may be slightly lower
    assert ours.cost == pytest.approx(ipopt.cost, rel=1e-6)


def test_state_bounds_are_respected_and_match_ipopt():
    c = load_case(CASES / "paper_example_1.py")
    model = discretize(c.system, "ddr", c.step)
    N = 10
    free = solve_linear_ocp(model, dataclasses.replace(c.problem, u_max=None), N)
    x_max = 0.9 * float(np.abs(free.x[1:-1]).max())
    problem = dataclasses.replace(c.problem, u_max=None, x_max=x_max)
    ipopt = TransitionOCP(compile_model(model), problem, N, solver="ipopt").solve()
    if not ipopt.success:
        pytest.skip("IPOPT finds this state bound infeasible")
    ours = solve_linear_ocp(model, problem, N)
    assert ours.success and np.abs(ours.x[1:-1]).max() <= x_max * (1 + 1e-12)
    assert ours.cost == pytest.approx(ipopt.cost, rel=1e-6)


@settings(max_examples=10)
@given(linear_ph_systems(n=st.integers(1, 4), m=st.just(1)), st.sampled_from(["ddr", "midpoint"]),
       st.integers(2, 9), st.data())
def test_random_linear_systems_match_dense_kkt(system_, scheme, N, data):
    model = discretize(system_, scheme, sp.Rational(1, 2))
    n = model.n
    x0 = data.draw(st.lists(st.integers(-3, 3), min_size=n, max_size=n))
    xN = data.draw(st.lists(st.integers(-3, 3), min_size=n, max_size=n))
    problem = TransitionProblem(x0=x0, xN=xN, u_max=None, horizons=(N,))
    X, U, cost, residual = dense_kkt(model, problem, N)
    assume(residual < 1e-8)          # x_N reachable in N steps
    assume(np.abs(U).max() < 1e6)
    ours = solve_linear_ocp(model, problem, N)
    assert ours.success, ours.status
    scale = 1 + abs(cost) + float(np.abs(U).max()) ** 2
    assert abs(ours.cost - cost) <= 1e-7 * scale


def test_nonlinear_models_are_refused():
    c = load_case(CASES / "paper_example_2.py")
    with pytest.raises(PHVerifyError):
        LinearQP(discretize(c.system, "ddr", 1))


def reduced_cost(model, X, U):
    """H(x_N) - H(x_0) + sum_k z_k^T W z_k with W = S - E built here exactly from A, Bd, Q, S: the objective on
    the dynamics, evaluated without the cancellation of sum_k z_k^T S z_k (see phverify.ocp.linear_qp)."""
    AB = sp.Matrix.hstack(model.linear.A, model.linear.Bd)
    Qs = model.system.Q
    W = model.stage_cost_matrix() - AB.T * Qs * AB / 2
    W[:model.n, :model.n] += Qs / 2                  # exact: structural zeros stay zero
    r = W.rank()
    lam, V = np.linalg.eigh(np.array(W.evalf(17), dtype=float))
    G = np.sqrt(lam[-r:])[:, None] * V[:, -r:].T     # W = G^T G: sum ||G z||^2 does not cancel
    Q = np.array(Qs.evalf(17), dtype=float)
    Z = np.hstack([X[:-1], U])
    return 0.5 * X[-1] @ Q @ X[-1] - 0.5 * X[0] @ Q @ X[0] + float(np.sum((Z @ G.T) ** 2))


@pytest.mark.parametrize("scheme, fraction", [("ddr", None), ("midpoint", 0.99)])
@pytest.mark.slow
def test_long_horizon_matches_ipopt(scheme, fraction):
    """N = 10^4, Example 1: the optimum drifts along M's undamped mode to |x| ~ 2500, so sum z^T S z on a
    trajectory that meets the dynamics to 1e-12 |x| carries ~1e-7 of cancellation; the exact comparison
    evaluates IPOPT's own trajectory in the stable reduced form. With an active bound, IPOPT's bound
    relaxation (1e-8 relative) is matched by relaxing ours the same way."""
    c = load_case(CASES / "paper_example_1.py")
    model = discretize(c.system, scheme, c.step)
    N = 10_000
    solver = LinearQP(model)
    problem = dataclasses.replace(c.problem, u_max=None)
    if fraction is not None:
        bound = fraction * float(np.abs(solver.solve(problem, N).u).max())
        problem = dataclasses.replace(problem, u_max=bound)
    ours = solver.solve(problem, N)
    assert ours.success, ours.status
    assert ours.cost == pytest.approx(reduced_cost(model, ours.x, ours.u), rel=1e-10)
    ipopt = solve_ocp(model, problem, N)
    assert ipopt.success
    # IPOPT's own objective is sum z^T S z on its trajectory: ~1e-6 relative of cancellation at this N
    assert ours.cost == pytest.approx(ipopt.cost, rel=1e-6 if fraction is None else 1e-5)
    if fraction is None:
        assert np.abs(ours.u).max() < 50
        assert ours.cost == pytest.approx(reduced_cost(model, ipopt.x, ipopt.u), rel=1e-8)
    else:
        assert np.abs(ours.u).max() <= problem.u_max * (1 + 1e-12)
        assert np.sum(np.abs(ours.u) >= problem.u_max * (1 - 1e-6)) >= 1     # the bound is active
        relaxed = solver.solve(dataclasses.replace(problem, u_max=problem.u_max * (1 + 1e-8)), N)
        assert relaxed.cost == pytest.approx(reduced_cost(model, ipopt.x, ipopt.u), rel=1e-8)
        assert relaxed.cost <= ours.cost


def test_transition_ocp_dispatches_linear_models_and_falls_back_to_ipopt(monkeypatch):
    c = load_case(CASES / "paper_example_1.py")
    model = discretize(c.system, "ddr", c.step)
    compiled = compile_model(model)
    N = 15
    ocp = TransitionOCP(compiled, c.problem, N)
    first, second = ocp.solve(start="straight-line"), ocp.solve(ocp.cold_start(), "zero")
    assert first.status == second.status == "linear_qp: optimal" and first.success
    assert (first.start, second.start) == ("straight-line", "zero") and first.cost == second.cost
    ipopt = solve_ocp(model, c.problem, N)
    assert first.cost == pytest.approx(ipopt.cost, rel=1e-8)
    X, U, w, cost, defects = ocp.symbols          # the second-stage problems still find the transcription
    assert w.numel() == model.n * (N + 1) + model.m * N

    import phverify.ocp.linear_qp as lq
    monkeypatch.setattr(lq, "solve_linear_ocp", lambda *a, **k: dataclasses.replace(first, success=False,
                                                                                    status="Residual_Too_Large"))
    fallback = TransitionOCP(compiled, c.problem, N).solve()
    assert fallback.status == "Solve_Succeeded" and fallback.success       # IPOPT's own status: IPOPT decided
    assert fallback.cost == pytest.approx(ipopt.cost, rel=1e-12)
    nonlinear = load_case(CASES / "paper_example_2.py")
    sol = TransitionOCP(compile_model(discretize(nonlinear.system, "ddr", 1)), nonlinear.problem, 10).solve()
    assert not sol.status.startswith("linear_qp")
