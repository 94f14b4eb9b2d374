"""dist(x, M) against closed forms: projection for subspaces, Newton / IPOPT nearest points for curves."""
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import phverify
import phverify.numeric.geometry
from phverify.numeric.geometry import derive_manifold

CASES = Path(__file__).resolve().parents[2] / "cases"
points = st.tuples(st.floats(-3, 3), st.floats(-3, 3))


def manifold_of(case_name):
    case = phverify.load_case(CASES / f"{case_name}.py")
    return derive_manifold(phverify.discretize(case.system, "ddr", case.step))


M2 = manifold_of("paper_example_2")
CURVE = manifold_of("nonlinear_pendulum_like")
T = np.linspace(-60, 60, 400_001)
CURVE_POINTS = np.column_stack([T, -2 * T / (1 + T**2)])   # x1^2 x2 + 2 x1 + x2 = 0  <=>  x2 = -2 x1 / (1 + x1^2)


@given(points)
def test_subspace_distance_is_the_closed_form(p):
    assert M2.is_subspace
    x = np.array(p)
    assert np.isclose(M2.distance(x[None])[0], abs(2 * x[0] + x[1]) / np.sqrt(5), atol=1e-12)


@settings(max_examples=15)
@given(points)
def test_curve_distance_matches_dense_sampling_of_the_closed_form(p):
    assert not CURVE.is_subspace
    x = np.array(p)
    brute = np.min(np.linalg.norm(CURVE_POINTS - x, axis=1))
    d = CURVE.distance(x[None])[0]
    assert d <= brute + 1e-9                 # IPOPT's point is on M, so it is never farther than the best sample
    assert d >= brute - 1e-3                 # and the sampled curve is fine enough to be within 1e-3


def test_anchors_lie_on_the_curve_and_stacked_distances_match_the_closed_form():
    """The 64 anchors (projected in stacked solves) satisfy x1^2 x2 + 2 x1 + x2 = 0, and the stacked
    nearest-point solve of 40 points (seeded from them) is within the dense sampling's resolution."""
    anchors = np.array(CURVE._anchors)
    assert len(anchors) >= 60
    x1, x2 = anchors[:, 0], anchors[:, 1]
    assert np.max(np.abs(x1**2 * x2 + 2 * x1 + x2)) < 1e-8
    X = np.random.default_rng(3).uniform(-3, 3, size=(40, 2))
    d = CURVE.distance(X)
    brute = np.array([np.min(np.linalg.norm(CURVE_POINTS - x, axis=1)) for x in X])
    assert np.all(d <= brute + 1e-9) and np.all(d >= brute - 1e-3)


CIRCLE = phverify.numeric.geometry.Manifold(tuple(sp.symbols("x1 x2")), (sp.Symbol("x1")**2 + sp.Symbol("x2")**2 - 1,),
                                            None)


def test_newton_keeps_the_near_point_of_a_circle_and_rejects_the_far_one():
    """Newton's method on the KKT system of min ||y - x|| over the unit circle, for x = (1/2, 0): from
    (1, 0) it converges to the nearest point; from (-1, 0) to the farthest point, a KKT point that
    is a maximum of the distance (the Lagrangian's Hessian on the tangent is 1 + 2 lam = -1/2 there, lam = -3/4), which
    must not be returned as a nearest point. The public distance is the closed form 1/2."""
    x = np.array([[0.5, 0.0], [0.5, 0.0]])
    Y = CIRCLE._newton(np.array([[1.0, 0.0], [-1.0, 0.0]]), x)
    assert np.allclose(Y[0], [1.0, 0.0], atol=1e-14)
    assert np.all(np.isnan(Y[1]))
    assert np.isclose(CIRCLE.distance(x[:1])[0], 0.5, atol=1e-12)


@settings(max_examples=25)
@given(st.tuples(st.floats(-3, 3), st.floats(-3, 3)).filter(lambda p: np.hypot(*p) > 1e-3))
def test_circle_distance_is_the_closed_form(p):
    """dist(x, unit circle) = | ||x|| - 1 | (the nearest point x / ||x||), from the Newton solves and
    the IPOPT fallback together."""
    x = np.array(p)
    assert np.isclose(CIRCLE.distance(x[None])[0], abs(np.linalg.norm(x) - 1), atol=1e-10)


@settings(max_examples=10)
@given(st.integers(0, 2**31 - 1))
def test_newtons_nearest_points_are_local_minima_on_the_curve(seed):
    """Every point Newton keeps lies on M (x2 = -2 x1 / (1 + x1^2)) and is a local minimum of the
    distance along it: moving along the curve by +-1e-4 in x1 is never closer. (From the same start,
    IPOPT may reach another local minimum; both are upper bounds of dist(x, M).)"""
    X = np.random.default_rng(seed).uniform(-3, 3, size=(20, 2))
    Y = CURVE._newton(X, X)
    kept = np.all(np.isfinite(Y), axis=1)
    assert kept.sum() >= 10
    x1, x2 = Y[kept, 0], Y[kept, 1]
    assert np.max(np.abs(x1**2 * x2 + 2 * x1 + x2)) < 1e-10
    d = np.linalg.norm(Y[kept] - X[kept], axis=1)
    for delta in (-1e-4, 1e-4):
        t = x1 + delta
        moved = np.column_stack([t, -2 * t / (1 + t**2)])
        assert np.all(np.linalg.norm(moved - X[kept], axis=1) >= d - 1e-12)


def test_a_structurally_singular_kkt_system_leaves_the_points_to_ipopt():
    """M given by a constant equation (1 = 0: M is empty) has a structurally singular KKT Jacobian, so
    Newton's method is not built; the distance is then what IPOPT gives: NaN, no point of M exists."""
    x1, x2 = sp.symbols("x1 x2")
    empty = phverify.numeric.geometry.Manifold((x1, x2), (sp.Integer(1),), None)
    assert empty._newton_rootfinder is None
    assert np.all(np.isnan(empty.distance(np.array([[0.0, 0.0], [1.0, 2.0]]))))


PLANES = phverify.numeric.geometry.Manifold(tuple(sp.symbols("x1 x2 x3")),
                                            (sp.Symbol("x1") * sp.Symbol("x2") * sp.Symbol("x3"),), None)


def test_a_tiny_residual_where_g_is_flat_is_not_taken_for_a_point_of_M():
    """M = {x1 x2 x3 = 0}: at x = (2e-5, 2e-5, 2e-5), g(x) = 8e-15 passes any absolute feasibility test,
    yet x is 2e-5 from M. Newton from x must not keep x (its first-order distance |g| / |grad g| is
    1.2e-5), and the distance is the closed form min |x_i|."""
    x = np.full((1, 3), 2e-5)
    assert np.all(np.isnan(PLANES._newton(x, x)))
    assert PLANES.distance(x)[0] == pytest.approx(2e-5, rel=1e-6)


@settings(max_examples=25)
@given(st.tuples(*[st.floats(-1, 1).filter(lambda v: abs(v) > 1e-3)] * 3), st.sampled_from([1.0, 1e-2, 1e-4]))
def test_distance_to_three_coordinate_planes_is_a_distance_to_one_of_them(p, scale):
    """dist(x, {x1 x2 x3 = 0}) near the planes' crossing (scale 1e-4: |g| ~ 1e-12) and away: never below
    the true distance min |x_i| (every point returned lies on M), and the distance to a point of M where
    the distance is locally least: the foot on one plane (|x_i|), on a crossing line or the origin."""
    x = scale * np.array(p)
    d = PLANES.distance(x[None])[0]
    a = np.abs(x)
    feet = [*a, np.hypot(a[0], a[1]), np.hypot(a[0], a[2]), np.hypot(a[1], a[2]), np.linalg.norm(a)]
    assert d >= a.min() * (1 - 1e-6) - 1e-9
    assert min(abs(d - f) for f in feet) <= 1e-6 * d + 1e-9, (d, feet)
