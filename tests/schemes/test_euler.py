"""Explicit Euler (phverify.schemes.euler), the negative control: its energy residual is
(h^2/2)||A x + B u||_Q^2 (hand-derived in the module docstring), so the energy balance must fail
with an exact counterexample whose value this test recomputes from the maps in floats, and no
finding that rests on the energy balance may be proved."""
import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from phverify import check, discretize
from phverify.core.findings import Status
from phverify.properties.energy_balance import quadratic_residual_matrix
from phverify.strategies import linear_ph_systems


@given(linear_ph_systems(n=st.integers(1, 3), m=st.integers(1, 2)), st.sampled_from([sp.Rational(1, 2), 1]),
       st.integers(0, 10**6))
@settings(deadline=None, max_examples=15)
def test_the_residual_is_half_h_squared_times_the_q_norm_of_the_vector_field(system, h, seed):
    model = discretize(system, "euler", h)
    Wr = np.array(quadratic_residual_matrix(model), dtype=float)
    J, R, Q, B = (np.array(M, dtype=float) for M in (system.J, system.R, system.Q, system.B))
    rng = np.random.default_rng(seed)
    x, u = rng.standard_normal(model.n), rng.standard_normal(model.m)
    v = (J - R) @ Q @ x + B @ u
    z = np.concatenate([x, u])
    assert z @ Wr @ z == pytest.approx(float(h) ** 2 / 2 * v @ Q @ v, rel=1e-9, abs=1e-12)


def test_check_reports_the_missing_energy_balance_with_a_counterexample(tmp_path):
    from pathlib import Path
    case = Path(__file__).resolve().parents[2] / "cases" / "paper_example_1.py"
    result = check(case, schemes=["euler"], checks=["structure", "energy", "manifold", "dissipativity"])
    balance = result.finding("euler", "energy_balance")
    assert balance.status is Status.FAILED and "explicit Euler" in balance.expected_by
    ce = balance.details["counterexample"]
    model = discretize(result.case.system, "euler", result.case.step)
    x, u = np.array([float(sp.Rational(v)) for v in ce["x"]]), np.array([float(sp.Rational(v)) for v in ce["u"]])
    Q = np.array(result.case.system.Q, dtype=float)
    x_next = np.array(model.linear.A, dtype=float) @ x + np.array(model.linear.Bd, dtype=float) @ u
    supplied = float(model.step) * u @ np.array(result.case.system.B, dtype=float).T @ Q @ x
    dissipated = float(model.step) * (Q @ x) @ np.array(result.case.system.R, dtype=float) @ (Q @ x)
    residual = (x_next @ Q @ x_next - x @ Q @ x) / 2 - supplied + dissipated
    assert residual == pytest.approx(float(sp.Rational(ce["residual"])), rel=1e-12) and residual != 0
    sd = result.finding("euler", "strict_dissipativity")
    assert sd.status is not Status.PROVED and sd.observation
    assert result.exit_code == 0          # the failures are the scheme's own, not contradictions


@given(linear_ph_systems(n=st.integers(2, 4), m=st.integers(1, 2)), st.sampled_from([sp.Rational(1, 3), 1]),
       st.integers(0, 10**6))
@settings(deadline=None, max_examples=15)
def test_symplectic_euler_solves_the_partitioned_equations_and_has_the_stated_residual(system, h, seed):
    model = discretize(system, "symplectic_euler", h)
    n, k, hf = system.n, system.n // 2, float(h)
    J, R, Q, B = (np.array(M, dtype=float) for M in (system.J, system.R, system.Q, system.B))
    A = (J - R) @ Q
    rng = np.random.default_rng(seed)
    x, u = rng.standard_normal(n), rng.standard_normal(system.m)
    # the partitioned Euler equations solved directly: implicit in x_1, explicit in x_2
    x1 = np.linalg.solve(np.eye(k) - hf * A[:k, :k], x[:k] + hf * A[:k, k:] @ x[k:] + hf * B[:k] @ u)
    x2 = x[k:] + hf * (A[k:, :k] @ x1 + A[k:, k:] @ x[k:] + B[k:] @ u)
    x_next = np.array(model.linear.A, dtype=float) @ x + np.array(model.linear.Bd, dtype=float) @ u
    np.testing.assert_allclose(x_next, np.concatenate([x1, x2]), rtol=1e-9, atol=1e-11)
    D = x_next - x
    expected = 0.5 * D @ Q @ np.diag([-1.0] * k + [1.0] * (n - k)) @ D
    Wr = np.array(quadratic_residual_matrix(model), dtype=float)
    z = np.concatenate([x, u])
    assert z @ Wr @ z == pytest.approx(expected, rel=1e-8, abs=1e-11)


def test_symplectic_euler_refuses_one_state_and_reports_its_missing_balance():
    from pathlib import Path

    from phverify.core.errors import UnsupportedError
    from phverify.core.model import PHSystem
    x = sp.Symbol("x", real=True)
    one = PHSystem(states=(x,), J=sp.Matrix([[0]]), R=sp.Matrix([[1]]), Q=sp.Matrix([[1]]), B=sp.Matrix([[1]]))
    with pytest.raises(UnsupportedError, match="positions"):
        discretize(one, "symplectic_euler", 1)
    case = Path(__file__).resolve().parents[2] / "cases" / "paper_example_1.py"
    result = check(case, schemes=["symplectic_euler"], checks=["structure", "energy", "manifold", "dissipativity"])
    balance = result.finding("symplectic_euler", "energy_balance")
    assert balance.status is Status.FAILED and "symplectic Euler" in balance.expected_by
    model = discretize(result.case.system, "symplectic_euler", result.case.step)
    ce = balance.details["counterexample"]
    z = sp.Matrix([sp.Rational(v) for v in ce["x"] + ce["u"]])
    assert (z.T * quadratic_residual_matrix(model) * z)[0, 0] == sp.Rational(ce["residual"]) != 0
    assert result.exit_code == 0


def test_symplectic_euler_refuses_a_singular_implicit_block():
    """A_11 is no pH block: here I - h A_11 = 0 at h = 1 (J = [[0, 2], [-2, 0]], Q = [[1, 1/2], [1/2, 1]],
    A_11 = 2 * 1/2 = 1), and the scheme says so instead of crashing."""
    from phverify.core.errors import UnsupportedError
    from phverify.core.model import PHSystem
    system = PHSystem.from_matrices([[0, 2], [-2, 0]], [[0, 0], [0, 0]],
                                    [[1, sp.Rational(1, 2)], [sp.Rational(1, 2), 1]], [[0], [1]])
    with pytest.raises(UnsupportedError, match="singular"):
        discretize(system, "symplectic_euler", 1)
