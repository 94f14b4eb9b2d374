"""The receding-horizon loop (phverify.ocp.receding) against an independent closed loop written
here: each step's OCP solved as a dense equality-constrained QP (numpy.linalg.solve on the full
KKT matrix built from A, Bd and the stage-cost matrix S, no bounds active), its first input
applied to x_{k+1} = A x_k + Bd u_k. Plus the properties the loop must have whatever the system:
the energy identity along the run, recursive feasibility under the terminal equality, and a
closed-loop cost never below the open-loop optimum of the same K steps."""
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from phverify import MPCProblem, discretize
from phverify.numeric.implicit import compile_model
from phverify.ocp.receding import energy_identity_residual, open_loop_reference, receding_horizon
from phverify.strategies import linear_ph_systems

FREE = 1e4   # an input bound that the tests' problems never reach


def dense_ocp(A, Bd, S, x0, N, xN=None):
    """min sum_k z_k^T S z_k s.t. x_{k+1} = A x_k + Bd u_k, x_0 = x0 (and x_N = xN): (u_0, value),
    or None when the KKT matrix is singular (the minimiser is not unique)."""
    n, m = Bd.shape
    nz = (N + 1) * n + N * m
    xi = lambda k: np.arange(k * n, (k + 1) * n)                                   # noqa: E731
    ui = lambda k: np.arange((N + 1) * n + k * m, (N + 1) * n + (k + 1) * m)       # noqa: E731
    H = np.zeros((nz, nz))
    for k in range(N):
        idx = np.r_[xi(k), ui(k)]
        H[np.ix_(idx, idx)] += 2 * S
    rows, rhs = [], []
    for k in range(N):
        C = np.zeros((n, nz))
        C[:, xi(k + 1)], C[:, xi(k)], C[:, ui(k)] = np.eye(n), -A, -Bd
        rows.append(C)
        rhs.append(np.zeros(n))
    for k, v in [(0, x0)] + ([(N, xN)] if xN is not None else []):
        C = np.zeros((n, nz))
        C[:, xi(k)] = np.eye(n)
        rows.append(C)
        rhs.append(np.asarray(v, dtype=float))
    C, b = np.vstack(rows), np.concatenate(rhs)
    K = np.block([[H, C.T], [C, np.zeros((len(b), len(b)))]])
    if np.linalg.cond(K) > 1e9:
        return None
    w = np.linalg.solve(K, np.concatenate([np.zeros(nz), b]))[:nz]
    return w[ui(0)], float(w @ H @ w) / 2


def independent_loop(A, Bd, S, x0, N, K, terminal):
    x, us, cost = np.asarray(x0, float), [], 0.0
    for _ in range(K):
        step = dense_ocp(A, Bd, S, x, N, np.zeros(len(x)) if terminal == "equality" else None)
        if step is None:
            return None
        u = step[0]
        z = np.concatenate([x, u])
        cost += float(z @ S @ z)
        us.append(u)
        x = A @ x + Bd @ u
    return np.array(us), cost


def matrices(model):
    L = model.linear
    return (np.array(L.A, dtype=float), np.array(L.Bd, dtype=float),
            np.array(model.stage_cost_matrix(), dtype=float))


@pytest.mark.slow
@given(linear_ph_systems(n=st.integers(1, 3), m=st.integers(1, 2), dissipative=True),
       st.sampled_from(["ddr", "midpoint"]), st.sampled_from(["equality", "none"]), st.integers(3, 5))
@settings(deadline=None, max_examples=10)
def test_the_loop_matches_an_independent_dense_kkt_closed_loop(system, scheme, terminal, N):
    model = discretize(system, scheme, 1)
    A, Bd, S = matrices(model)
    n = model.n
    x0 = tuple(float(v) for v in np.linspace(1, -0.5, n))
    K = 6
    reference = independent_loop(A, Bd, S, x0, N, K, terminal)
    assume(reference is not None)                   # a unique minimiser at every step
    compiled = compile_model(model)
    mpc = MPCProblem(x0=x0, terminal=terminal, horizons=(N,), steps=K, u_max=FREE)
    run = receding_horizon(compiled, mpc, N, np.zeros(n), np.zeros(model.m))
    assume(run.feasible)                            # the equality end may be out of reach (uncontrollable pair)
    u, cost = reference
    assert np.abs(run.u).max() < FREE / 10          # the bounds stayed inactive, as the dense QP assumes
    np.testing.assert_allclose(run.u, u, rtol=1e-6, atol=1e-7)
    assert run.cost == pytest.approx(cost, rel=1e-7, abs=1e-8)
    assert energy_identity_residual(compiled, run) < 1e-10
    V = open_loop_reference(compiled, mpc, run).best
    independent = dense_ocp(A, Bd, S, x0, K, run.x[-1])
    if independent is not None:
        assert V.cost == pytest.approx(independent[1], rel=1e-7, abs=1e-8)
    assert run.cost >= V.cost - 1e-7 * (1 + abs(V.cost))


@pytest.mark.slow
@given(linear_ph_systems(n=st.integers(2, 3), m=st.integers(1, 2), dissipative=True),
       st.floats(0.2, 2.0), st.integers(2, 6))
@settings(deadline=None, max_examples=10)
def test_recursive_feasibility_under_the_terminal_equality(system, u_max, N):
    """Once the first OCP is feasible, every later one is: the shifted solution closed with u_s = 0
    reaches x_s = 0 and respects the bounds."""
    model = discretize(system, "ddr", 1)
    compiled = compile_model(model)
    mpc = MPCProblem(x0=(1.0,) * model.n, terminal="equality", horizons=(N,), steps=8, u_max=u_max)
    run = receding_horizon(compiled, mpc, N, np.zeros(model.n), np.zeros(model.m))
    assert run.feasible or run.steps == 0, run.failure
    if run.steps:
        assert np.abs(run.u).max() <= u_max * (1 + 1e-7)
        assert energy_identity_residual(compiled, run) < 1e-9


def test_first_input_uniqueness_on_hand_derived_cases():
    """Lossless (R = 0) with the terminal equality: the cost H(z_N) - H(z_0) is the same for every
    admissible input, so with N m > n inputs the first one is free; a lossless system without
    terminal condition only pays H(z_N), which N m > n inputs can reach in many ways; Example 1
    (m = 1, the dissipation sees every input through the states) has a unique one."""
    from pathlib import Path

    from phverify import PHSystem, load_case
    from phverify.ocp.receding import first_input_unique
    lossless = discretize(PHSystem.from_matrices([[0, 1], [-1, 0]], [[0, 0], [0, 0]], [[1, 0], [0, 1]], [[0], [1]]),
                          "ddr", 1)
    assert first_input_unique(lossless, 5, "equality") is False
    assert first_input_unique(lossless, 5, "none") is False
    example_1 = load_case(Path(__file__).resolve().parents[2] / "cases" / "paper_example_1.py")
    assert first_input_unique(discretize(example_1.system, "ddr", 1), 5, "equality") is True
