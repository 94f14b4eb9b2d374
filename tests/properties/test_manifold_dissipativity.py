"""Manifold M, Assumption 8, strict dissipativity (Theorem 9, Proposition 4) and
steady states (Proposition 11), asserted against truth computed independently here
(numpy / exact sympy straight from J, R, Q, B, h), not from phverify's own maps."""
import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import phverify
from phverify.core.findings import Status
from phverify.core.region import Box
from phverify.properties import assumption_8, energy_balance, manifold, steady_state, strict_dissipativity
from phverify.properties.spec import SchemeContext
from phverify.strategies import linear_ph_systems, pd_matrices, psd_matrices, skew_matrices, steps

ORDER = [energy_balance, manifold, assumption_8, strict_dissipativity, steady_state]


def run_checks(model, upto="steady_state", problem=None):
    ctx = SchemeContext(model, problem, Box.around([], model.n), 0)
    for mod in ORDER:
        f = mod.check(ctx)
        ctx.findings[f.name] = f
        if f.name == upto:
            break
    return ctx.findings


@pytest.fixture
def fast_search(monkeypatch):
    """Fewer samples for the many-system Hypothesis tests (the fixed cases keep the defaults)."""
    monkeypatch.setattr(strict_dissipativity, "SAMPLES", 5000)
    monkeypatch.setattr(strict_dissipativity, "HYPOTHESIS_POINTS", 30)


# --- independent truth ---------------------------------------------------------------

def j_minus_exact(system, h):
    h = sp.Rational(h)
    return sp.eye(system.n) - h / 2 * (system.J - system.R) * system.Q


def kernel_operator(system, h):
    """R Q J_-^{-1} (exact): ker R^{1/2} = ker R, so M = ker of this matrix."""
    return system.R * system.Q * j_minus_exact(system, h).inv()


def numeric_F_singular_values(system, h):
    """Singular values of R^{1/2} Q J_-^{-1} via R's eigen-decomposition (numpy only)."""
    n = system.n
    J = np.array(system.J, dtype=float)
    R = np.array(system.R, dtype=float)
    Q = np.array(system.Q, dtype=float)
    Jm = np.eye(n) - h / 2 * (J - R) @ Q
    w, V = np.linalg.eigh(R)
    Rhalf = V @ np.diag(np.sqrt(np.clip(w, 0, None))) @ V.T
    return np.linalg.svd(Rhalf @ Q @ np.linalg.inv(Jm), compute_uv=False)


def same_linear_equations(equations, expected, states):
    """Do the equation strings span the same row space as the expected linear forms?"""
    rows = lambda exprs: sp.Matrix([[sp.Poly(sp.sympify(e, locals={str(s): s for s in states}), *states)
                                     .coeff_monomial(s) for s in states] for e in exprs]) \
        if exprs else sp.zeros(0, len(states))
    A, E = rows(equations), rows(expected)
    return A.rank() == E.rank() == sp.Matrix.vstack(A, E).rank()


def example(name):
    return phverify.load_case(f"cases/{name}.py")


# --- R > 0 and R = 0 ---------------------------------------------------------------

X1, X2 = sp.symbols("x1 x2")


@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
def test_positive_definite_damping_gives_trivial_manifold(scheme):
    system = phverify.PHSystem(states=(X1, X2), J=[[0, 1], [-1, 0]], R=sp.eye(2), Q=sp.eye(2), B=[[1], [0]])
    model = phverify.discretize(system, scheme=scheme, step=1)
    found = run_checks(model, upto="assumption_8")
    m = found["manifold"]
    assert m.details["jacobian_rank"] == 2 and m.details["kernel_dim"] == 0
    normal = phverify.numeric.geometry.derive_manifold(model).normal
    assert normal.rank() == 2                                   # M = {0}
    assert phverify.numeric.geometry.derive_manifold(model).distance(np.array([[3.0, 4.0]]))[0] == pytest.approx(5.0)
    a1 = found["assumption_8"]
    assert a1.status is Status.NOT_APPLICABLE       # outside the paper's setting, not a counterexample
    assert a1.details["s"] == 0
    assert "s = dim ker DF = 0" in a1.evidence


@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
def test_zero_damping_gives_whole_space(scheme):
    system = phverify.PHSystem(states=(X1, X2), J=[[0, 1], [-1, 0]], R=sp.zeros(2), Q=sp.eye(2), B=[[1], [0]])
    model = phverify.discretize(system, scheme=scheme, step=1)
    found = run_checks(model, upto="assumption_8")
    assert found["manifold"].details["equations"] == []
    assert found["manifold"].details["kernel_dim"] == 2
    M = phverify.numeric.geometry.derive_manifold(model)
    assert M.equations == () and M.distance(np.array([[3.0, -7.0]]))[0] == 0.0
    a1 = found["assumption_8"]
    assert a1.status is Status.NOT_APPLICABLE
    assert a1.details["s"] == 2 == model.n


# --- Example 1 -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def example_1():
    case = example("paper_example_1")
    return case, {s: run_checks(phverify.discretize(case.system, scheme=s, step=case.step)) | {
        "_model": phverify.discretize(case.system, scheme=s, step=case.step)} for s in ("ddr", "midpoint")}


@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
def test_example_1_manifold(example_1, scheme):
    case, runs = example_1
    found = runs[scheme]
    p1, p2, q = case.system.states
    assert same_linear_equations(found["manifold"].details["equations"], [p1 - p2 + q], case.system.states)
    assert found["manifold"].details["kernel_dim"] == 2
    assert found["manifold"].details["jacobian_rank"] == 1
    # independent: ker R Q J_-^{-1} is the plane with normal (1, -1, 1)
    K = kernel_operator(case.system, case.step)
    assert K.rank() == 1
    for v in K.nullspace():
        assert (sp.Matrix([[1, -1, 1]]) * v)[0] == 0


def test_example_1_ddr_strictly_dissipative_with_exact_c(example_1):
    case, runs = example_1
    sd = runs["ddr"]["strict_dissipativity"]
    assert sd.status is Status.PROVED
    s = numeric_F_singular_values(case.system, float(case.step))
    c_true = s[s > 1e-12].min()
    assert sd.details["c"] > 0
    # c is a certified rational lower bound of the smallest non-zero singular value
    assert c_true * (1 - 1e-8) <= sd.details["c"] <= c_true
    assert sd.details["counterexample"] is None
    # Theorem 9's inequality, independently, at random points: ||F x|| >= c dist(x, M)
    rng = np.random.default_rng(1)
    X = rng.normal(size=(200, 3)) * 3
    n_unit = np.array([1.0, -1.0, 1.0]) / np.sqrt(3)
    dist = np.abs(X @ n_unit)
    F = np.array(runs["ddr"]["_model"].linear.Fx, dtype=float)
    assert np.all(np.linalg.norm(X @ F.T, axis=1) >= c_true * dist - 1e-12)


def test_example_1_midpoint_counterexample_replays(example_1):
    case, runs = example_1
    sd = runs["midpoint"]["strict_dissipativity"]
    assert sd.status is Status.FAILED
    ce = sd.details["counterexample"]
    assert ce is not None
    x0 = np.array([float(sp.sympify(v)) for v in ce["x0"]])
    u = np.array([float(sp.sympify(v)) for v in ce["u"]])
    xN = np.array([float(sp.sympify(v)) for v in ce["xN"]])
    h = float(case.step)
    J, R, Q, B = (np.array(getattr(case.system, k), dtype=float) for k in "JRQB")
    K = (J - R) @ Q
    Jm, Jp = np.eye(3) - h / 2 * K, np.eye(3) + h / 2 * K
    x1 = np.linalg.solve(Jm, Jp @ x0 + h * B @ u)
    np.testing.assert_allclose(x1, xN, atol=1e-12)
    np.testing.assert_allclose(x1, -x0, atol=1e-12)
    y = 0.5 * B.T @ Q @ np.linalg.solve(Jm, 2 * x0 + h * B @ u)
    assert abs(h * u @ y) < 1e-12                               # zero stage cost
    n_unit = np.array([1.0, -1.0, 1.0]) / np.sqrt(3)
    assert abs(x0 @ n_unit) > 0.1                               # dist(x0, M) > 0
    assert ce["dist_x0_M"] == pytest.approx(abs(x0 @ n_unit))


def test_example_1_ddr_steady_states(example_1):
    case, runs = example_1
    st_f = runs["ddr"]["steady_state"]
    assert st_f.status is Status.PROVED
    system, h = case.system, sp.Rational(case.step)
    Jm = j_minus_exact(system, h)
    A = Jm.inv() * (2 * sp.eye(3) - Jm)                         # J_-^{-1} J_+
    Bd = h * system.B
    F = kernel_operator(system, h)
    basis = st_f.details["zero_cost_basis"]
    assert len(basis) == st_f.details["zero_cost_dim"] >= 1
    for z in basis:
        x = sp.Matrix([sp.Rational(v) for v in z["x"]])
        u = sp.Matrix([sp.Rational(v) for v in z["u"]])
        assert A * x + Bd * u == x
        assert F * x == sp.zeros(3, 1)
        x_aut = A * x
        stage = h * (u.T * (system.B.T * system.Q * x_aut + h / 2 * system.B.T * system.Q * system.B * u))[0]
        assert stage == 0
    # independent dimension of S = {x = Ax + Bd u, F x = 0}
    S = sp.Matrix.vstack(sp.Matrix.hstack(A - sp.eye(3), Bd), sp.Matrix.hstack(F, sp.zeros(3, 1)))
    assert len(S.nullspace()) == st_f.details["zero_cost_dim"]


# --- Example 2 -----------------------------------------------------------------------

def test_example_2_manifold_and_dissipativity():
    case = example("paper_example_2")
    model = phverify.discretize(case.system, scheme="ddr", step=case.step)
    found = run_checks(model, upto="strict_dissipativity")
    x1, x2 = case.system.states
    assert same_linear_equations(found["manifold"].details["equations"], [2 * x1 + x2], case.system.states)
    sd = found["strict_dissipativity"]
    assert sd.status is Status.PROVED                       # proved on V: c certified by interval arithmetic
    assert "certified on V" in sd.evidence
    assert sd.details["c"] > 0
    # the certified c on V = [-1, 1]^2 against the closed form: ||F|| / dist = 2 sqrt(5) (4r + 1) / (16 r^2 + 8r + 7)
    # with r = ||x||^2, decreasing in r for r >= 0 (derivative numerator -64 r^2 - 32 r + 20 < 0 for r > 0.4), so
    # the minimum over the square sits at its corners, r = 2 (and 0 <= r <= 0.4 gives larger values)
    exact = 2 * np.sqrt(5) * (4 * 2 + 1) / (16 * 4 + 8 * 2 + 7)
    certified = found["assumption_8"].details["c_certified"]
    assert 0.9 * exact <= certified <= exact
    # independent: c dist <= ||F|| at random points of the region V = [-1, 1]^2 the
    # constant was estimated on, with F(x) = G Q J_-(x)^{-1} x
    assert found["assumption_8"].details["region"] == {"lower": [-1.0, -1.0], "upper": [1.0, 1.0]}
    rng = np.random.default_rng(5)
    c = sd.details["c"]
    for x in rng.uniform(-1, 1, size=(200, 2)):
        r = (4 * (x @ x) + 1) ** 2 / 4
        Jm = np.eye(2) - 0.5 * (np.array([[0, 1], [-1, 0]]) - np.diag([r, 0])) @ np.diag([2.0, 1.0])
        w = np.linalg.solve(Jm, x)
        Fnorm = np.sqrt(r) * abs(2 * w[0])
        dist = abs(2 * x[0] + x[1]) / np.sqrt(5)
        assert c * dist <= Fnorm * (1 + 1e-6) + 1e-9


# --- random linear pH systems ----------------------------------------------------------

SETTINGS = settings(max_examples=6, deadline=None, suppress_health_check=list(HealthCheck))


@SETTINGS
@given(linear_ph_systems(n=st.integers(1, 3), m=st.integers(1, 2)))
def test_random_ddr_never_fails_strict_dissipativity(fast_search, system):
    model = phverify.discretize(system, scheme="ddr", step=1)
    found = run_checks(model, upto="strict_dissipativity")
    assert found["strict_dissipativity"].status is not Status.FAILED, found["strict_dissipativity"].evidence


@SETTINGS
@given(linear_ph_systems(n=st.integers(1, 3), m=st.integers(1, 2), dissipative=True))
def test_random_midpoint_fails_when_input_leaves_manifold(fast_search, system):
    K = kernel_operator(system, 1)
    leaves = any(any(v != 0 for v in K * system.B[:, j]) for j in range(system.m))
    assume(leaves)
    model = phverify.discretize(system, scheme="midpoint", step=1)
    found = run_checks(model, upto="strict_dissipativity")
    sd = found["strict_dissipativity"]
    assert sd.status is Status.FAILED, sd.evidence
    ce = sd.details["counterexample"]["exact"]     # the exact rationals behind the float fields
    x0 = sp.Matrix([sp.Rational(v) for v in ce["x0"]])
    u = sp.Matrix([sp.Rational(v) for v in ce["u"]])
    Jm = j_minus_exact(system, 1)
    x1 = Jm.inv() * ((2 * sp.eye(system.n) - Jm) * x0 + system.B * u)
    assert x1 == -x0 == sp.Matrix([sp.Rational(v) for v in ce["xN"]])
    assert K * x0 != sp.zeros(system.n, 1)                       # x0 outside M


@st.composite
def systems_with_inputs_in_manifold(draw):
    n = draw(st.integers(2, 3))
    J, R, Q = draw(skew_matrices(n)), draw(psd_matrices(n, st.integers(1, n - 1))), draw(pd_matrices(n))
    K = R * Q * (sp.eye(n) - (J - R) * Q / 2).inv()
    kernel = K.nullspace()
    b = kernel[draw(st.integers(0, len(kernel) - 1))]
    b = b * sp.ilcm(*[sp.fraction(v)[1] for v in b])             # integer column in ker K
    xs = sp.symbols(f"x1:{n + 1}")
    return phverify.PHSystem(states=xs, J=J, R=R, Q=Q, B=b)


def test_midpoint_input_inside_manifold_is_strictly_dissipative():
    x1, x2 = sp.symbols("x1 x2")
    system = phverify.PHSystem(states=(x1, x2), J=sp.zeros(2), R=sp.diag(1, 0), Q=sp.eye(2), B=[[0], [1]])
    model = phverify.discretize(system, scheme="midpoint", step=1)
    sd = run_checks(model, upto="strict_dissipativity")["strict_dissipativity"]
    assert sd.status is Status.PROVED
    assert sd.details["counterexample"] is None
    assert sd.details["c"] == pytest.approx(numeric_F_singular_values(system, 1.0).max())


@SETTINGS
@given(systems_with_inputs_in_manifold())
def test_random_midpoint_input_inside_manifold_is_proved(fast_search, system):
    assert kernel_operator(system, 1) * system.B == sp.zeros(system.n, 1)
    model = phverify.discretize(system, scheme="midpoint", step=1)
    sd = run_checks(model, upto="strict_dissipativity")["strict_dissipativity"]
    assert sd.status is Status.PROVED, sd.evidence


@pytest.mark.slow
def test_hypothesis_search_finds_a_violation_the_samples_missed():
    """Example 1's DDR with c three times its exact value (c^2 = 12/25 at h = 1): the inequality
    fails wherever dist(x, M) dominates. Without samples the batched Hypothesis search must find such
    a point; the point it returns violates the inequality when recomputed here from the matrices
    (M = ker R Q J_-^{-1}, :func:`kernel_operator`)."""
    from phverify.run.case import load_case
    system = load_case("cases/paper_example_1.py").system
    model = phverify.discretize(system, scheme="ddr", step=1)
    ctx = SchemeContext(model, None, Box.around([[1, 1, 1]], 3), 0)
    c = 3 * float(sp.sqrt(sp.Rational(12, 25)))
    found, covered = strict_dissipativity.hypothesis_search(ctx, c, np.array([10.0]), examples=5)
    assert covered >= 10
    assert found is not None and found["slack"] < -strict_dissipativity.TOLERANCE
    x, u = np.array(found["x0"]), np.array(found["u"])
    L = model.linear
    A, Bd, Cy, Dy = (np.array(M, dtype=float) for M in (L.A, L.Bd, L.Cy, L.Dy))
    Q = np.array(system.Q, dtype=float)
    _, s, Vt = np.linalg.svd(np.array(kernel_operator(system, 1), dtype=float))
    normal = Vt[s > 1e-12]                               # rows spanning the orthogonal complement of M
    dist2 = float(np.sum((normal @ x) ** 2))
    x_next = A @ x + Bd @ u
    supply = float(u @ (Cy @ x + Dy @ u))                 # h = 1: l = h u^T y
    assert (x_next @ Q @ x_next - x @ Q @ x) / 2 > supply - c**2 * dist2
    found, covered = strict_dissipativity.hypothesis_search(ctx, 0.999 * c / 3, np.array([10.0]), examples=5)
    assert found is None and covered >= 0.9 * 5 * strict_dissipativity.HYPOTHESIS_BATCH   # distinct points


@pytest.mark.slow
def test_hypothesis_search_batches_fit_a_large_state():
    """n = 160 (the chain benchmark's size): ten points of 161 floats overflow a Hypothesis example's
    buffer, so the batch shrinks to fit; the search still covers its points and finds no violation
    for a strictly dissipative system (J = 0, R = Q = I, B = e_1: M = {0})."""
    n = 160
    system = phverify.PHSystem(states=sp.symbols(f"x1:{n + 1}"), J=sp.zeros(n, n), R=sp.eye(n), Q=sp.eye(n),
                               B=[[1]] + [[0]] * (n - 1))
    model = phverify.discretize(system, scheme="ddr", step=1)
    ctx = SchemeContext(model, None, Box.around([[1] * n], n), 0)
    batch = strict_dissipativity.hypothesis_batch(n + 1)
    assert 1 <= batch < strict_dissipativity.HYPOTHESIS_BATCH
    found, covered = strict_dissipativity.hypothesis_search(ctx, 0.1, np.array([10.0]), examples=3, batch=batch)
    assert found is None and covered >= 0.9 * 3 * batch


@given(linear_ph_systems(dissipative=True), steps(), st.sampled_from(["ddr", "midpoint"]), st.booleans())
@settings(max_examples=20, deadline=None)
def test_dissipation_factor_check_in_step_coordinates_agrees_with_the_dense_one(system, h, scheme, doubled):
    """d(x, 0) = h||F(x)||^2 decided in the step coordinates (D_ww = h G_T) and on the dense matrices
    (W_xx = h F^T F) give the same answer, for the scheme's model and for one whose dissipation is doubled
    in both forms consistently (so the step still agrees and only the factor check can see it)."""
    import dataclasses

    from phverify.properties.manifold import dissipation_mismatch
    model = phverify.discretize(system, scheme, h)
    L = model.linear
    if doubled:
        L = dataclasses.replace(L, W=2 * L.W, step=dataclasses.replace(L.step, D=2 * L.step.D))
    assert L.step_agrees and L.gram_agrees
    fast = dissipation_mismatch(dataclasses.replace(model, linear=L))
    dense = dissipation_mismatch(dataclasses.replace(model, linear=dataclasses.replace(L, step=None)))
    assert (fast is None) == (dense is None) == (not doubled)


def test_a_point_too_large_for_hypothesis_is_not_searched_and_the_evidence_says_so(monkeypatch):
    """Above HYPOTHESIS_MAX_DIMENSION coordinates Hypothesis cannot generate one point (its example
    buffer is bounded): the search is skipped, the result and the evidence say so, and the vectorised
    samples still decide (here forced at Example 1's dimension 4)."""
    from phverify.run.case import load_case
    monkeypatch.setattr(strict_dissipativity, "HYPOTHESIS_MAX_DIMENSION", 3)
    case = load_case("cases/paper_example_1.py")
    result = phverify.check(case, schemes=["ddr"], checks=["structure", "energy", "manifold", "dissipativity"])
    finding = result.finding("ddr", "strict_dissipativity")
    sampled = finding.details["sampled"]
    assert sampled["hypothesis_examples"] == 0 and "4 coordinates" in sampled["hypothesis_skipped"]
    assert "no Hypothesis search (a point (x, u) has 4 coordinates" in finding.evidence
    assert finding.status is Status.PROVED and sampled["samples"] > 0


def test_hypothesis_generates_points_of_the_largest_searched_dimension():
    """HYPOTHESIS_MAX_DIMENSION is within what one Hypothesis example can hold."""
    from hypothesis import Phase
    drawn = []
    d = strict_dissipativity.HYPOTHESIS_MAX_DIMENSION

    @settings(max_examples=5, database=None, deadline=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
    @given(st.lists(st.tuples(*[st.floats(-1, 1, allow_nan=False) for _ in range(d)]), min_size=1, max_size=1))
    def draw(points):
        drawn.append(len(points[0]))

    draw()
    assert drawn and set(drawn) == {d}
