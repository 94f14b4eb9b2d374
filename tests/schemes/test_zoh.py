"""The exact (zero-order-hold) scheme: energy balance to round-off, and its maps, supplied and
dissipated energies against an independent fine-step integration of the continuous-time system."""
from fractions import Fraction

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from phverify.ocp.zoh import solve as solve_zoh
from phverify.run.case import load_case
from phverify.schemes import SCHEMES, exact_step
from phverify.schemes import zoh as exact
from phverify.strategies import linear_ph_systems, steps

SETTINGS = settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _floats(M):
    return np.array(sp.Matrix(M).evalf(17).tolist(), dtype=float)


def integrate(system, h, x0, U):
    """x(t), int u^T y dt and int ||R^{1/2} Q x||^2 dt over len(U) steps of length h, inputs held."""
    J, R, Q, B = (_floats(getattr(system, k)) for k in ("J", "R", "Q", "B"))
    A = (J - R) @ Q
    n = len(x0)
    x, supplied, dissipated = np.array(x0, float), 0.0, 0.0
    for u in U:
        def rhs(t, w, u=u):
            xs = w[:n]
            return np.concatenate([A @ xs + B @ u, [u @ B.T @ Q @ xs, xs @ Q @ R @ Q @ xs]])
        sol = solve_ivp(rhs, (0, h), np.concatenate([x, [0.0, 0.0]]), method="DOP853", rtol=1e-12, atol=1e-13)
        x, supplied, dissipated = sol.y[:n, -1], supplied + sol.y[n, -1], dissipated + sol.y[n + 1, -1]
    return x, supplied, dissipated


def test_not_a_default_scheme():
    assert "exact" not in SCHEMES      # analysed only when named (EXTRA_SCHEMES)
    model = exact.discretize(load_case("cases/paper_example_1.py").system, 1)
    assert model.linear is None and model.provable is False


@SETTINGS
@given(linear_ph_systems(), steps(), st.integers(0, 2**31 - 1))
def test_energy_balance_round_off(system, h, seed):
    model = exact.discretize(system, h)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        x, u = rng.normal(size=system.n), rng.normal(size=system.m)
        z = np.concatenate([x, u])
        scale = 1.0 + abs(z @ model.S @ z) + abs(z @ model.W @ z) + 0.5 * abs(x @ model.Q @ x)
        assert abs(model.energy_residual(x, u)) <= 1e-10 * scale
    assert np.linalg.eigvalsh(model.W).min() >= -1e-10 * (1 + np.abs(model.W).max())


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(linear_ph_systems(n=st.integers(1, 3)), steps(), st.integers(0, 2**31 - 1))
def test_maps_and_energies_against_integration(system, h, seed):
    model = exact.discretize(system, h)
    rng = np.random.default_rng(seed)
    x0, U = rng.normal(size=system.n), rng.normal(size=(3, system.m))
    xT, supplied, dissipated = integrate(system, float(h), x0, U)
    x, s, d = x0, 0.0, 0.0
    for u in U:
        z = np.concatenate([x, u])
        s, d = s + z @ model.S @ z, d + z @ model.W @ z
        x = model.Ad @ x + model.Bd @ u
    scale = 1 + np.abs(x0).max() + np.abs(U).max()
    assert np.allclose(x, xT, atol=1e-8 * scale)
    assert abs(s - supplied) <= 1e-8 * scale**2
    assert abs(d - dissipated) <= 1e-8 * scale**2


def test_ocp_cost_is_the_integrated_supplied_energy():
    """Example 1: the optimal cost of the exact model equals int u^T y dt of its optimal
    piecewise-constant input applied to the continuous-time system (solve_ivp)."""
    case = load_case("cases/paper_example_1.py")
    for h in (sp.Integer(1), sp.Rational(1, 2)):
        model = exact.discretize(case.system, h)
        sol = solve_zoh(model, case.problem, int(10 / h))
        assert sol.success
        xT, supplied, _ = integrate(case.system, float(h), np.array(case.problem.x0, float), sol.u)
        assert np.allclose(xT, case.problem.xN, atol=1e-7)
        assert supplied == pytest.approx(sol.cost, rel=1e-7, abs=1e-9)


def test_closed_form_scalar():
    """x' = -r x + u (J = 0, R = r, Q = 1, B = 1): Ad = e^{-rh}, Bd = (1 - e^{-rh})/r,
    dissipation of (x, 0) = r x^2 (1 - e^{-2rh}) / (2r)."""
    from phverify import PHSystem
    r, h = 2.0, 0.5
    system = PHSystem(states=sp.symbols("x1:2"), J=[[0]], R=[[2]], Q=[[1]], B=[[1]])
    model = exact.discretize(system, sp.Rational(1, 2))
    assert model.Ad[0, 0] == pytest.approx(np.exp(-r * h), rel=1e-14)
    assert model.Bd[0, 0] == pytest.approx((1 - np.exp(-r * h)) / r, rel=1e-14)
    assert model.W[0, 0] == pytest.approx((1 - np.exp(-2 * r * h)) / 2, rel=1e-13)


def test_costs_approach_the_continuous_time_optimum_as_h_goes_to_0():
    """Example 1, T = 10. The exact scheme restricts the continuous-time problem to inputs held on
    [kh, (k+1)h], so its costs J(h) are upper bounds of the continuous-time optimum that can only fall
    under refinement. Measured against J(h/16) as the reference (issue 10): the gap J(h) - J(h/16) is
    positive and shrinks at least like h (first order in the hold time). The DDR approaches the same
    limit: |J_ddr(h) - J_exact(h)| shrinks as h -> 0."""
    import sympy as sp

    from phverify import discretize, load_case, solve_ocp
    from phverify.schemes import zoh as exact_scheme
    case = load_case("cases/paper_example_1.py")
    T = 10

    def J_exact(q):
        return solve_zoh(exact_scheme.discretize(case.system, sp.Rational(1, q)), case.problem, T * q).cost

    def J_ddr(q):
        return solve_ocp(discretize(case.system, "ddr", sp.Rational(1, q)), case.problem, T * q, check=False).cost

    gaps = [J_exact(q) - J_exact(16 * q) for q in (1, 2, 4)]
    assert all(g > 0 for g in gaps)
    assert gaps[0] / gaps[1] >= 1.5 and gaps[1] / gaps[2] >= 1.5
    differences = [abs(J_ddr(q) - J_exact(q)) for q in (16, 64, 160)]
    assert differences[0] > differences[1] > differences[2]
    assert differences[2] < 5e-3 * abs(J_exact(160))


def test_ipopt_fallback_agrees_with_the_structured_qp_and_takes_per_component_bounds():
    """The exact scheme's IPOPT transcription (used when phverify.ocp.linear_qp fails or the bounds differ
    per component) reaches the structured QP's optimum of the same convex QP, and with u_max given per
    input it keeps every input within its own bound."""
    import dataclasses

    import sympy as sp

    from phverify import load_case
    from phverify.ocp.linear_qp import LinearQP
    from phverify.schemes import zoh as exact_scheme
    case = load_case("cases/paper_example_1.py")
    model = exact_scheme.discretize(case.system, sp.Rational(1, 2))
    structured = LinearQP(model).solve(case.problem, 40)
    from phverify.ocp.transcription import ipopt_linear_qp
    fallback = ipopt_linear_qp(model.Ad, model.Bd, model.S, case.problem, 40)
    assert structured.success and fallback.success
    assert fallback.cost == pytest.approx(structured.cost, rel=1e-8)
    bound = 0.8 * float(np.abs(structured.u).max())         # active: the optimum above exceeds it
    bounded = solve_zoh(model, dataclasses.replace(case.problem, u_max=(bound,)), 40)
    assert bounded.success and np.abs(bounded.u).max() <= bound * (1 + 1e-8)
    assert bounded.cost > structured.cost                    # an active tighter bound raises the optimum


def min_max_input(A, Bd, x0, xN, N):
    """min ||u||_inf over the inputs that reach xN from x0 in N steps, by the condensed LP
    x_N - A^N x_0 = sum_k A^(N-1-k) Bd u_k (independent of phverify's sparse formulation)."""
    import scipy.optimize as so
    n, m = Bd.shape
    G = np.hstack([np.linalg.matrix_power(A, N - 1 - k) @ Bd for k in range(N)])
    rhs = np.asarray(xN, float) - np.linalg.matrix_power(A, N) @ np.asarray(x0, float)
    nu = G.shape[1]
    c = np.zeros(nu + 1)
    c[-1] = 1
    A_ub = np.block([[np.eye(nu), -np.ones((nu, 1))], [-np.eye(nu), -np.ones((nu, 1))]])
    r = so.linprog(c, A_ub=A_ub, b_ub=np.zeros(2 * nu), A_eq=np.hstack([G, np.zeros((n, 1))]), b_eq=rhs,
                   bounds=[(None, None)] * (nu + 1), method="highs")
    assert r.status == 0
    return r.x[-1]


@pytest.mark.parametrize("N", [20, 40])
def test_reachability_decided_where_the_simplex_fails(N):
    """The 5-mass chain's exact scheme at h = 1 needs |u| >= 42 to reach x_N (condensed LP), so under
    u_max = 20 x_N is unreachable. At N = 40 HiGHS's simplex stops in numerical trouble on the sparse LP
    (at N = 20 it decides itself), and ``reachable`` must still decide (by the interior-point method),
    not report reachable. With u_max = 50 it is reachable."""
    import dataclasses

    from phverify.ocp.transcription import reachable
    case = load_case("cases/msd_chain_5.py")
    model = exact.discretize(case.system, sp.Integer(1))
    problem = case.problem
    needed = min_max_input(model.Ad, model.Bd, problem.x0, problem.xN, N)
    assert needed > 40
    assert reachable(model.Ad, model.Bd, problem, N) is False
    assert reachable(model.Ad, model.Bd, dataclasses.replace(problem, u_max=50), N) is True


# --- the exact scheme in phverify check (ExactScheme: rounded matrices, exact kernels) ---------------

def _unobservable(F: sp.Matrix, A: sp.Matrix) -> sp.Matrix:
    """ker [F; F A; ...; F A^(k-1)] by sympy's own nullspace (independent of phverify.core.qq)."""
    rows = sp.Matrix.vstack(*[F * A**i for i in range(A.rows)])
    basis = rows.nullspace()
    return sp.Matrix.hstack(*basis) if basis else sp.zeros(A.rows, 0)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(linear_ph_systems(n=st.integers(1, 3), m=st.integers(1, 2)), steps(min_value=Fraction(1, 2)))
def test_the_exact_kernel_is_the_kernel_of_the_float_dissipation_form(system, h):
    """ker W (W from the Van Loan integral, floats) equals ker dissipation_normal (rational) as subspaces,
    and the check model's W' keeps that kernel exactly while staying within rounding of W."""
    float_model = exact.discretize(system, h)
    N = np.array(exact.dissipation_normal(system).tolist(), dtype=float).reshape(-1, system.n + system.m)
    W = float_model.W
    scale = max(1.0, float(np.abs(W).max()))
    lam, V = np.linalg.eigh(W)
    kernel = V[:, lam <= 1e-9 * scale]
    assert kernel.shape[1] == system.n + system.m - N.shape[0]
    if N.size:
        assert np.abs(N @ kernel).max(initial=0.0) <= 1e-6 * np.abs(N).max()
    model = exact.SCHEME.discretize(system, exact_step(h))
    Wc = model.linear.W
    basis = exact.dissipation_normal(system)
    null = sp.Matrix.hstack(*basis.nullspace()) if basis.rows else sp.eye(system.n + system.m)
    assert (Wc * null).is_zero_matrix if null.cols else True
    assert np.abs(np.array(Wc, dtype=float) - W).max() <= 1e-10 * scale


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(linear_ph_systems(n=st.integers(2, 3), m=st.integers(1, 2)), steps())
def test_the_strict_dissipativity_decision_is_the_unobservable_subspace_criterion(system, h):
    """(*) w.r.t. M = {d(x, 0) = 0} holds iff the x-part of ker W = unobs([RQ, 0], Abar) lies in
    M = unobs(RQ, A): computed here with sympy from the definitions, against the check's decision."""
    from phverify.certify.linear_decision import decide
    n, m = system.n, system.m
    A = (system.J - system.R) * system.Q
    Abar = sp.diag(A, sp.zeros(m, m))
    Abar[:n, n:] = system.B
    K = _unobservable(sp.Matrix.hstack(system.R * system.Q, sp.zeros(n, m)), Abar)
    M = _unobservable(system.R * system.Q, A)
    projected = K[:n, :]
    holds = sp.Matrix.hstack(M, projected).rank() == M.rank()
    model = exact.SCHEME.discretize(system, exact_step(h))
    normal = sp.Matrix.vstack(*[v.T for v in M.T.nullspace()]) if M.cols else sp.eye(n)
    decision = decide(model.linear.W, normal if M.cols < n else sp.zeros(0, n), n)
    assert decision.status == ("proved" if holds else "failed")
    if decision.status == "failed":
        x, u = (sp.Matrix(v) for v in decision.counterexample)
        z = sp.Matrix.vstack(x, u)
        obs = sp.Matrix.vstack(*[sp.Matrix.hstack(system.R * system.Q, sp.zeros(n, m)) * Abar**i
                                 for i in range(n + m)])
        assert (obs * z).is_zero_matrix            # d(x, u) = 0 exactly: R Q x(t) = 0 for all t
        assert not (normal * x).is_zero_matrix     # and x is off M


def test_check_with_the_exact_scheme_proves_only_what_rests_on_exact_structure():
    from phverify import check
    from phverify.core.findings import Status
    result = check("cases/paper_example_1.py", schemes=["exact"])
    findings = {f.name: f for f in result.schemes["exact"].findings}
    proved = {name for name, f in findings.items() if f.status is Status.PROVED}
    assert proved <= {"invertibility", "manifold"} and "manifold" in proved
    assert findings["energy_balance"].status is Status.PASSED and "rounded" in findings["energy_balance"].evidence
    sd = findings["strict_dissipativity"]
    assert sd.status is Status.FAILED and sd.observation
    x = np.array([float(sp.Rational(v)) for v in sd.details["counterexample"]["x0"]])
    u = np.array([float(sp.Rational(v)) for v in sd.details["counterexample"]["u"]])
    _, _, dissipated = integrate(result.case.system, float(result.case.step), x, [u])
    assert abs(dissipated) <= 1e-12                       # an independent integration: nothing dissipated
    assert findings["steady_state"].status is Status.PASSED
    assert result.exit_code == 0
    from phverify.report.json_report import case_json
    models = case_json(result)["models"]["exact"]
    assert "float64" in models["rounded"] and models["exact_under_rounding"] == ["invertibility", "manifold"]


def test_without_the_energy_group_the_exact_scheme_still_decides_on_its_exact_kernel():
    """Strict dissipativity of a rounded model is decided on d itself whatever else ran: deciding on
    l - (H(x+) - H(x)) would decide on rounding noise (a 'not positive semidefinite' at -1e-32)."""
    from phverify import check
    from phverify.core.findings import Status
    result = check("cases/paper_example_1.py", schemes=["exact"], checks=["structure", "manifold", "dissipativity"])
    sd = result.finding("exact", "strict_dissipativity")
    assert sd.status is Status.FAILED and "not positive semidefinite" not in sd.evidence
    assert sd.details["counterexample"]["x0"] == ["0", "0", "1"] and sd.details["rounded"]


def test_a_rounded_steady_state_failure_is_shown_at_the_pair_where_it_is_largest():
    """A hand-built rounded model with x+ = x (every pair steady), d = 0 and l = h u x_1: l - d is
    off-diagonal in (x, u), so the failing pair must mix x_1 and u (|l - d| = h/2 at (e_1 + e_u)/sqrt 2)."""
    from phverify.core.region import Box
    from phverify.properties import steady_state
    from phverify.properties.spec import SchemeContext
    from phverify.schemes.linear import linear_model
    system = load_case("cases/rlc_circuit.py").system
    model = linear_model(system, sp.Integer(1), "rounded_test", sp.eye(2), sp.zeros(2, 1), sp.Matrix([[1, 0]]),
                         sp.zeros(1, 1), sp.zeros(3, 3), rounded="a test rounding")
    finding = steady_state.check(SchemeContext(model, None, Box((-1, -1), (1, 1)), 0))
    assert finding.status.value == "failed"
    assert abs(finding.details["counterexample"]["gap"]) == pytest.approx(0.5)
