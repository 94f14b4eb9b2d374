"""General Hamiltonians (issue 9): discrete gradients, the DDR of Definition 5, and its
DT-OCP, against independent truth — exact identities, the explicit DDR of Proposition 7,
a closed form of M derived by hand, and an independent CasADi transcription."""
import casadi as ca
import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import phverify
from phverify.core.findings import Status
from phverify.numeric.geometry import derive_manifold
from phverify.numeric.gradients import casadi_gradient
from phverify.numeric.implicit import compile_model
from phverify.schemes import ddr_general
from phverify.schemes.gradients import discrete_gradient
from phverify.strategies import hamiltonians, linear_ph_systems, nonlinear_ph_systems

SETTINGS = dict(deadline=None, suppress_health_check=list(HealthCheck))


def symbols(n, name):
    return sp.symbols(f"{name}1:{n + 1}", real=True)


# --- discrete gradients ------------------------------------------------------------------

@settings(max_examples=20, **SETTINGS)
@given(st.integers(1, 3).flatmap(lambda n: st.tuples(st.just(n), hamiltonians(symbols(n, "x"), transcendental=True))),
       st.sampled_from(["mean", "coordinate"]))
@pytest.mark.slow
def test_discrete_gradient_property_holds_exactly(n_and_H, kind):
    """(w - v)^T grad_bar H|_v^w = H(w) - H(v) as a symbolic identity."""
    n, H = n_and_H
    xs = symbols(n, "x")
    v, w = symbols(n, "v"), symbols(n, "w")
    g = discrete_gradient(H, xs, kind).symbolic(v, w)
    lhs = (sp.Matrix(w) - sp.Matrix(v)).dot(g)
    rhs = H.xreplace(dict(zip(xs, w))) - H.xreplace(dict(zip(xs, v)))
    assert sp.simplify(sp.cancel(sp.together(sp.expand(lhs - rhs)))) == 0


@settings(max_examples=20, **SETTINGS)
@given(st.integers(1, 3).flatmap(lambda n: st.tuples(st.just(n), hamiltonians(symbols(n, "x"), transcendental=True))),
       st.sampled_from(["mean", "coordinate"]), st.integers(0, 2**16))
@pytest.mark.slow
def test_numeric_gradient_is_finite_and_consistent_near_and_on_the_diagonal(n_and_H, kind, seed):
    n, H = n_and_H
    xs = symbols(n, "x")
    grad = discrete_gradient(H, xs, kind)
    V, W = ca.SX.sym("v", n), ca.SX.sym("w", n)
    f = ca.Function("g", [V, W], [casadi_gradient(grad)(V, W)])
    rng = np.random.default_rng(seed)
    v = rng.uniform(-2, 2, n)
    exact_gradient = np.array([float(sp.diff(H, s).xreplace(dict(zip(xs, v)))) for s in xs])
    for gap in (0.0, 1e-12, 1e-8, 1e-5):
        w = v + gap * rng.choice([-1.0, 1.0], n)
        if gap:
            w[0] = v[0]                  # one coordinate exactly on the diagonal, the others off it
        value = np.array(f(v, w)).ravel()
        assert np.all(np.isfinite(value))
        # a discrete gradient is a consistent approximation: grad_bar H|_v^w = grad H(v) + O(|w - v|)
        assert np.allclose(value, exact_gradient, rtol=1e-6, atol=1e-6 + 100 * gap), (gap, value, exact_gradient)
        # the discrete-gradient property numerically, to round-off
        Hv, Hw = (float(H.xreplace(dict(zip(xs, p)))) for p in (v, w))
        assert abs((w - v) @ value - (Hw - Hv)) <= 1e-12 * (1 + abs(Hv))
    w = v + rng.uniform(-1, 1, n)
    symbolic = grad.symbolic(symbols(n, "v"), symbols(n, "w"))
    at = {**dict(zip(symbols(n, "v"), v)), **dict(zip(symbols(n, "w"), w))}
    assert np.allclose(np.array(f(v, w)).ravel(), [float(e.xreplace(at)) for e in symbolic], atol=1e-12)


def test_mean_gradient_of_a_quadratic_is_half_Q_v_plus_w_and_coordinate_differs_for_non_diagonal_Q():
    x1, x2 = symbols(2, "x")
    v, w = symbols(2, "v"), symbols(2, "w")
    Q = sp.Matrix([[2, 1], [1, 3]])
    H = (sp.Matrix([x1, x2]).T * Q * sp.Matrix([x1, x2]))[0] / 2
    mean = discrete_gradient(H, (x1, x2), "mean").symbolic(v, w)
    assert (mean - Q * (sp.Matrix(v) + sp.Matrix(w)) / 2).applyfunc(sp.expand) == sp.zeros(2, 1)
    coordinate = discrete_gradient(H, (x1, x2), "coordinate").symbolic(v, w)
    assert (coordinate - mean).applyfunc(sp.expand) != sp.zeros(2, 1)


# --- the DDR of Definition 5 against Proposition 7 ---------------------------------------

@settings(max_examples=12, **SETTINGS)
@given(st.one_of(linear_ph_systems(n=st.integers(1, 3)), nonlinear_ph_systems(n=st.integers(2, 3))),
       st.sampled_from([1, sp.Rational(1, 2)]))
@pytest.mark.slow
def test_quadratic_H_through_definition_5_equals_the_explicit_ddr_exactly(system, h):
    explicit = phverify.discretize(system, "ddr", h)
    general = ddr_general.discretize(system, sp.Rational(h), "mean")
    a = sp.Matrix(general.aut)
    x_aut = explicit.next_state.xreplace({u: 0 for u in explicit.inputs})        # Proposition 7's x^aut
    at = dict(zip(a, x_aut))
    simplify = lambda M: M.applyfunc(lambda e: sp.cancel(sp.together(e)))
    assert simplify(general.residual.xreplace(at)) == sp.zeros(system.n, 1)      # x^aut solves r(x, a) = 0
    assert simplify(general.next_state.xreplace(at) - explicit.next_state) == sp.zeros(system.n, 1)
    assert simplify(general.output.xreplace(at) - explicit.output) == sp.zeros(system.m, 1)
    assert sp.cancel(sp.together(general.dissipation.xreplace(at) - explicit.dissipation)) == 0
    assert sp.cancel(sp.together(general.stage_cost.xreplace(at) - explicit.stage_cost)) == 0


@settings(max_examples=8, **SETTINGS)
@given(hamiltonians(symbols(2, "x"), transcendental=True), st.sampled_from(["mean", "coordinate"]))
@pytest.mark.slow
def test_energy_balance_of_definition_5_is_proved_for_random_hamiltonians(H, kind):
    x1, x2 = symbols(2, "x")
    system = phverify.PHSystem(states=(x1, x2), J=[[0, 1 + x1**2], [-(1 + x1**2), 0]],
                               R=[[0, 0], [0, 1 + x2**2]], B=[[1], [1]], H=H + x1**4)   # never quadratic
    result = phverify.check(_case(system), checks=["energy"], schemes=["ddr"])
    finding = result.finding("ddr", "energy_balance")
    assert finding.status is Status.PROVED, finding.evidence


def _case(system, problem=None):
    from pathlib import Path

    from phverify.run.case import Case
    return Case(Path("generated.py"), system, problem)


# --- M, the step and the OCP on the paper-style cases -------------------------------------

def test_pendulum_manifold_is_the_hand_derived_curve():
    """On M friction does no work: grad_bar_p H = (p + p^aut)/2 = 0, so p^aut = -p and q^aut = q,
    and the q-row of the step gives -p = p - h sin q: M = {2p = h sin q}."""
    case = phverify.load_case("cases/damped_pendulum.py")
    h = float(case.step)
    model = phverify.discretize(case.system, "ddr", case.step)
    M = derive_manifold(model)
    X = np.random.default_rng(3).uniform(-1.5, 1.5, (40, 2))
    P = M.project(X)
    assert np.max(np.abs(2 * P[:, 1] - h * np.sin(P[:, 0]))) < 1e-8


def ddr_step_by_hand(name, h):
    """The implicit DDR residual and output written out by hand for the two cases (AVF gradients)."""
    x, a, u = ca.SX.sym("x", 2), ca.SX.sym("a", 2), ca.SX.sym("u")
    if name == "pendulum":    # H = p^2/2 + 1 - cos q, R = diag(0, 1/2), B = e2
        d = a[0] - x[0]
        gq = ca.if_else(ca.fabs(d) > 1e-6, (ca.cos(x[0]) - ca.cos(a[0])) / ca.if_else(ca.fabs(d) > 1e-6, d, 1),
                        ca.sin((x[0] + a[0]) / 2))
        g = ca.vertcat(gq, (x[1] + a[1]) / 2)
        r = a - x - h * ca.vertcat(g[1], -g[0] - 0.5 * g[1])
        nxt = a + h * ca.vertcat(0, u)
        y = (a[1] + nxt[1]) / 2
    else:                     # Duffing: H = q^2/2 + q^4/4 + p^2/2, R = diag(0, 1/4), B = e2
        q, qa = x[0], a[0]
        g = ca.vertcat((q + qa) / 2 + (q**3 + q**2 * qa + q * qa**2 + qa**3) / 4, (x[1] + a[1]) / 2)
        r = a - x - h * ca.vertcat(g[1], -g[0] - 0.25 * g[1])
        nxt = a + h * ca.vertcat(0, u)
        y = (a[1] + nxt[1]) / 2
    return ca.Function("r", [x, a], [r]), ca.Function("stage", [a, u], [nxt, h * u * y])


def independent_solve(name, h, x0, xN, u_max, N, guesses):
    residual, stage = ddr_step_by_hand(name, h)
    opti = ca.Opti()
    X, A, U = opti.variable(2, N + 1), opti.variable(2, N), opti.variable(1, N)
    cost = 0
    for k in range(N):
        opti.subject_to(residual(X[:, k], A[:, k]) == 0)
        nxt, l = stage(A[:, k], U[:, k])
        opti.subject_to(X[:, k + 1] == nxt)
        cost += l
    opti.subject_to(X[:, 0] == x0)
    opti.subject_to(X[:, N] == xN)
    opti.subject_to(opti.bounded(-u_max, U, u_max))
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": 0}, {"print_level": 0, "sb": "yes", "tol": 1e-11})
    best = np.inf
    for Xg, Ug in guesses:
        opti.set_initial(X, Xg.T)
        opti.set_initial(U, Ug.T)
        opti.set_initial(A, Xg[1:].T)
        try:
            best = min(best, float(opti.solve().value(cost)))
        except RuntimeError:
            continue
    return best


@pytest.mark.parametrize("name, path", [("pendulum", "cases/damped_pendulum.py"),
                                        ("duffing", "cases/duffing_oscillator.py")])
@pytest.mark.slow
def test_solve_ocp_agrees_with_an_independent_transcription(name, path):
    case = phverify.load_case(path)
    h, p = float(case.step), case.problem
    model = phverify.discretize(case.system, "ddr", case.step)
    compiled = compile_model(model)
    rng = np.random.default_rng(0)
    for N in (10, 20, 40):
        sol = phverify.solve_ocp(model, p, horizon=N)
        s = np.linspace(0, 1, N + 1)[:, None]
        line = ((1 - s) * np.array(p.x0) + s * np.array(p.xN), np.zeros((N, 1)))
        zero = (np.vstack([p.x0, np.zeros((N - 1, 2)), p.xN]), np.zeros((N, 1)))
        randoms = [(np.vstack([p.x0, rng.uniform(-1, 1, (N - 1, 2)), p.xN]), rng.uniform(-1, 1, (N, 1)))
                   for _ in range(2)]
        reference = independent_solve(name, h, p.x0, p.xN, p.u_max, N, [line, zero] + randoms)
        assert sol.cost == pytest.approx(reference, abs=1e-6), (N, sol.cost, reference)
        # energy balance along the optimum: sum of supplied minus dissipated energy = H(x_N) - H(x_0)
        from phverify.numeric.compile import batch
        supplied = batch(compiled.stage_cost, sol.x[:-1], sol.u).sum()
        dissipated = batch(compiled.dissipation, sol.x[:-1], sol.u).sum()
        dH = float(compiled.H(sol.x[-1])) - float(compiled.H(sol.x[0]))
        assert abs(supplied - dissipated - dH) < 1e-8


@pytest.mark.slow
def test_case_with_a_general_hamiltonian_runs_end_to_end():
    result = phverify.check("cases/duffing_oscillator.py", horizons=(5, 10, 20, 40, 80))
    ddr = {f.name: f for f in result.schemes["ddr"].findings}
    assert ddr["energy_balance"].status is Status.PROVED
    assert all(f.status.holds for f in ddr.values()), {k: (f.status, f.evidence) for k, f in ddr.items()}
    assert "quadratic H" in ddr["turnpike"].evidence          # says the theorems do not cover it
    assert result.schemes["midpoint"].unsupported


def test_two_inputs_with_their_own_bounds():
    x1, x2 = sp.symbols("x1 x2")
    system = phverify.PHSystem(states=(x1, x2), J=[[0, 1], [-1, 0]],
                               R=[[(4 * (x1**2 + x2**2) + 1) ** 2 / 4, 0], [0, 0]], Q=[[2, 0], [0, 1]],
                               B=[[1, 0], [0, 1]])
    model = phverify.discretize(system, "ddr", 1)
    loose = phverify.TransitionProblem(x0=(2, 1), xN=(1, 1), u_max=(5, 5), horizons=(10,))
    tight = phverify.TransitionProblem(x0=(2, 1), xN=(1, 1), u_max=(0.5, 5), horizons=(10,))
    free, bounded = (phverify.solve_ocp(model, p, horizon=10) for p in (loose, tight))
    assert np.abs(free.u[:, 0]).max() > 0.5                      # the loose optimum needs |u_1| > 0.5 ...
    assert np.all(np.abs(bounded.u[:, 0]) <= 0.5 + 1e-7)         # ... the tight bound holds for u_1 alone
    assert not np.allclose(bounded.u, free.u, atol=1e-3)           # the bound changed the optimum
    assert bounded.cost >= free.cost - 1e-9                      # a smaller admissible set costs no less
    assert tight.describe_bounds() == "|u_1| <= 0.5, |u_2| <= 5"
    with pytest.raises(phverify.core.errors.DimensionError, match="u_max has 2 entries, the system has 1 input"):
        phverify.TransitionProblem(x0=(2, 1), xN=(1, 1), u_max=(5, 2)).check_dimension(2, 1)


def test_coordinate_gradient_on_a_quadratic_case_is_reported_as_not_proposition_7(tmp_path):
    x1, x2 = sp.symbols("x1 x2")
    system = phverify.PHSystem(states=(x1, x2), J=[[0, 1], [-1, 0]], R=[[1, 0], [0, 0]], Q=[[2, 1], [1, 2]],
                               B=[[1], [0]])
    model = phverify.discretize(system, "ddr", 1, gradient="coordinate")
    assert model.implicit and "differs from" in model.equations[0][0]
    result = phverify.check(_case(system), schemes=["ddr"], checks=["structure", "energy", "manifold"],
                            gradient="coordinate")
    assert result.finding("ddr", "energy_balance").status is Status.PROVED
    case = tmp_path / "coordinate.py"
    case.write_text("import sympy as sp\nimport phverify\nx1, x2 = sp.symbols('x1 x2')\n"
                    "system = phverify.PHSystem(states=(x1, x2), J=[[0, 1], [-1, 0]], R=[[1, 0], [0, 0]],"
                    " Q=[[2, 1], [1, 2]], B=[[1], [0]])\ngradient = 'sideways'\n")
    with pytest.raises(phverify.CaseError, match="gradient = 'sideways' is not a discrete gradient"):
        phverify.load_case(case)
