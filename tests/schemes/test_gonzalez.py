"""The Gonzalez (midpoint) discrete gradient (phverify.schemes.gradients, kind "gonzalez") against
hand-derived values: in one dimension every discrete gradient is the divided difference
(H(w) - H(v)) / (w - v); for H = x1^4/4 + x2^2/2 at v = (0, 0), w = (2, 1) the formula gives
grad H(m) = (1, 1/2) with m = (1, 1/2), bracket H(w) - H(v) - grad H(m).(w - v) = 4.5 - 2.5 = 2 and
||w - v||^2 = 5, so (1 + 4/5, 1/2 + 2/5) = (9/5, 9/10); for quadratic H it is 1/2 Q (v + w)
(Proposition 7). Plus the discrete-gradient identity on random Hamiltonians (Hypothesis) and the
CasADi form: equal to the symbolic one off the diagonal, finite (grad H) on it."""
import numpy as np
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from phverify import check
from phverify.numeric.gradients import casadi_gradient
from phverify.schemes.gradients import discrete_gradient
from phverify.strategies import hamiltonians

x1, x2 = sp.symbols("x1 x2", real=True)
V = sp.symbols("v1 v2", real=True)
W = sp.symbols("w1 w2", real=True)


def test_one_dimension_gives_the_divided_difference():
    x, v, w = sp.symbols("x v w", real=True)
    grad = discrete_gradient(x**4 / 4, (x,), "gonzalez")
    value = grad.symbolic([v], [w])[0]
    assert sp.simplify(value - (w**3 + w**2 * v + w * v**2 + v**3) / 4) == 0


def test_the_hand_computed_two_dimensional_value():
    grad = discrete_gradient(x1**4 / 4 + x2**2 / 2, (x1, x2), "gonzalez")
    value = grad.symbolic([0, 0], [2, 1])
    assert list(value) == [sp.Rational(9, 5), sp.Rational(9, 10)]


def test_quadratic_h_gives_proposition_7s_gradient():
    Q = sp.Matrix([[2, 1], [1, 3]])
    x = sp.Matrix([x1, x2])
    grad = discrete_gradient((x.T * Q * x)[0] / 2, (x1, x2), "gonzalez")
    expected = Q * (sp.Matrix(V) + sp.Matrix(W)) / 2
    assert (grad.symbolic(V, W) - expected).applyfunc(sp.expand).is_zero_matrix


@given(st.data())
@settings(deadline=None, max_examples=15)
def test_it_is_a_discrete_gradient_and_its_casadi_form_agrees(data):
    H = data.draw(hamiltonians((x1, x2), transcendental=data.draw(st.booleans())))
    grad = discrete_gradient(H, (x1, x2), "gonzalez")
    g = grad.symbolic(V, W)
    identity = sum((w - v) * gi for v, w, gi in zip(V, W, g)) - (H.subs({x1: W[0], x2: W[1]}) -
                                                                  H.subs({x1: V[0], x2: V[1]}))
    assert sp.simplify(sp.together(identity)) == 0
    numeric = casadi_gradient(grad)
    rng = np.random.default_rng(data.draw(st.integers(0, 10**6)))
    v, w = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
    symbolic = [float(e.subs({**dict(zip(V, v)), **dict(zip(W, w))})) for e in g]
    np.testing.assert_allclose(np.array(numeric(v, w)).ravel(), symbolic, rtol=1e-9, atol=1e-9)
    on_diagonal = np.array(numeric(v, v)).ravel()
    gradient = [float(sp.diff(H, s).subs({x1: v[0], x2: v[1]})) for s in (x1, x2)]
    np.testing.assert_allclose(on_diagonal, gradient, rtol=1e-9, atol=1e-9)


def test_the_implicit_ddr_with_the_gonzalez_gradient_proves_its_energy_balance():
    from pathlib import Path
    case = Path(__file__).resolve().parents[2] / "cases" / "duffing_oscillator.py"
    result = check(case, schemes=["ddr"], checks=["structure", "energy"], gradient="gonzalez")
    assert result.finding("ddr", "energy_balance").status.value == "proved"
