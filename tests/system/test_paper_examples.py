"""Exact checks against the formulas stated in the paper (Section 6) and docs/design.md."""
from pathlib import Path

import pytest
import sympy as sp

import phverify
from phverify.core.findings import Status
from phverify.core.region import Box
from phverify.properties import energy_balance
from phverify.properties.spec import SchemeContext

CASES = Path(__file__).resolve().parents[2] / "cases"


@pytest.fixture(scope="module")
def example2():
    return phverify.load_case(CASES / "paper_example_2.py")


@pytest.fixture(scope="module")
def example1():
    return phverify.load_case(CASES / "paper_example_1.py")


def sym(system, name):
    return next(s for s in system.states if s.name == name)


def test_example2_J_minus_at_h1(example2):
    system = example2.system
    x1, x2 = sym(system, "x1"), sym(system, "x2")
    norm2 = x1**2 + x2**2
    model = phverify.discretize(system, "ddr", 1)
    paper = sp.Matrix([[1 + (4 * norm2 + 1) ** 2 / 4, -sp.Rational(1, 2)], [1, 1]])
    assert model.J_minus.shape == (2, 2)
    assert (model.J_minus - paper).applyfunc(sp.simplify).is_zero_matrix


def test_example2_F_at_h1(example2):
    system = example2.system
    x1, x2 = sym(system, "x1"), sym(system, "x2")
    norm2 = x1**2 + x2**2
    h1 = 8 * norm2 + 2
    h2 = 16 * norm2**2 + 8 * norm2 + 7
    model = phverify.discretize(system, "ddr", 1)
    F = model.manifold_map
    # the factor of R = diag(r, 0) is (sqrt(r), 0): its zero row is dropped, so F has one row
    assert F.shape == (1, 1)
    assert sp.simplify(F[0] - h1 / h2 * (2 * x1 + x2)) == 0


@pytest.mark.parametrize("h", [sp.Rational(1, 100), sp.Rational(1, 10), sp.Rational(1, 2), 1, 2])
def test_example2_F_for_any_step(example2, h):
    """By hand: (J - R)Q = [[-2r, 1], [-2, 0]], so J_- = [[1 + h r, -h/2], [h, 1]],
    det J_- = 1 + h r + h^2/2 and F(x) = sqrt(r) (2 x1 + h x2) / det J_-,
    r = (4||x||^2 + 1)^2 / 4. Hence M = {2 x1 + h x2 = 0}, which tends to the
    continuous-time turnpike {x1 = 0} as h -> 0."""
    system = example2.system
    x1, x2 = sym(system, "x1"), sym(system, "x2")
    h = sp.Rational(h)
    r = (4 * (x1**2 + x2**2) + 1) ** 2 / 4
    model = phverify.discretize(system, "ddr", h)
    by_hand = (4 * (x1**2 + x2**2) + 1) / 2 * (2 * x1 + h * x2) / (1 + h * r + h**2 / 2)
    assert sp.simplify(model.manifold_map[0] - by_hand) == 0
    assert sp.simplify(model.det_J_minus - (1 + h * r + h**2 / 2)) == 0

    numerator, denominator = sp.fraction(sp.factor(model.manifold_map[0]))
    linear = 2 * x1 + h * x2
    quotient, remainder = sp.div(sp.Poly(numerator, x1, x2), sp.Poly(linear, x1, x2))
    assert remainder.is_zero
    # the rest of F never vanishes for real x: F = 0  <=>  2 x1 + h x2 = 0
    assert sp.factor(quotient.as_expr()).is_positive or sp.factor(-quotient.as_expr()).is_positive
    assert sp.expand(denominator).is_positive


def test_example2_step_one_tenth_manifold(example2):
    system = example2.system
    x1, x2 = sym(system, "x1"), sym(system, "x2")
    model = phverify.discretize(system, "ddr", sp.Rational(1, 10))
    numerator, _ = sp.fraction(sp.factor(model.manifold_map[0]))
    ratio = sp.cancel(numerator / (2 * x1 + x2 / 10))
    assert sp.fraction(ratio)[1].free_symbols == set()   # (2 x1 + x2/10) divides the numerator
    assert sp.factor(ratio).is_positive or sp.factor(-ratio).is_positive


def test_example2_energy_balance_proved(example2):
    model = phverify.discretize(example2.system, "ddr", 1)
    finding = energy_balance.check(SchemeContext(model, None, Box.around([], 2), 0))
    assert finding.status is Status.PROVED


def test_example2_midpoint_is_unsupported(example2):
    with pytest.raises(phverify.UnsupportedError, match="constant J and R"):
        phverify.discretize(example2.system, "midpoint", 1)


@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
def test_example1_manifold_is_the_paper_plane(example1, scheme):
    """At h = 1 both schemes have ker R^{1/2} Q J_-^{-1} = {x1 - x2 + x3 = 0}."""
    model = phverify.discretize(example1.system, scheme, 1)
    kernel = model.linear.normal.nullspace()
    assert len(kernel) == 2
    plane_normal = sp.Matrix([1, -1, 1])
    for v in kernel:
        assert (plane_normal.T * v)[0] == 0
    assert sp.Matrix.hstack(*kernel).rank() == 2
    # the normal rows span the same line as the plane's normal
    assert sp.Matrix.vstack(model.linear.normal, plane_normal.T).rank() == 1


def test_example1_kernel_independent_of_factor(example1):
    """ker R^{1/2} Q J_-^{-1} computed from the textbook data, with R^{1/2} replaced by
    R itself (same kernel): J_- = I - (1/2)(J - R) Q at h = 1."""
    s = example1.system
    Jm = sp.eye(3) - sp.Rational(1, 2) * (s.J - s.R) * s.Q
    kernel = (s.R * s.Q * Jm.inv()).nullspace()
    assert all(v[0] - v[1] + v[2] == 0 for v in kernel) and len(kernel) == 2
