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
