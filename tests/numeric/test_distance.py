"""dist(x, M) against closed forms: projection for subspaces, IPOPT nearest point for curves."""
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import phverify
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
