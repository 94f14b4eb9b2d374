"""The downward pass's start (a longer optimum cut short) and the shared DT-OCP solver."""
import numpy as np
import pytest

import phverify
from phverify.numeric.implicit import compile_model
from phverify.ocp import starts
from phverify.ocp.transcription import TransitionOCP


def test_compressed_cuts_the_resting_stretch_and_keeps_the_ends():
    rest = np.array([0.5, -1.0])
    X = np.vstack([[2.0, 1.0], np.repeat(rest[None], 8, axis=0), [1.0, 1.0]])      # N' = 9
    U = np.arange(9.0)[:, None]
    Xc, Uc = starts.compressed(X, U, 4)
    assert Xc.shape == (5, 2) and Uc.shape == (4, 1)
    np.testing.assert_array_equal(Xc[0], X[0])
    np.testing.assert_array_equal(Xc[-1], X[-1])
    np.testing.assert_array_equal(Xc[1:-1], np.repeat(rest[None], 3, axis=0))   # only resting states were cut
    assert Uc[0, 0] == 0.0 and Uc[-1, 0] == 8.0                                  # the approach and departure inputs
    with pytest.raises(ValueError):
        starts.compressed(X, U, 9)


def test_equal_models_share_one_solver_per_horizon():
    first = phverify.load_case("cases/paper_example_2.py")
    boxed = phverify.load_case("cases/paper_example_2_state_bound.py")   # the same system, another bound
    a = compile_model(phverify.discretize(first.system, "ddr", 1))
    b = compile_model(phverify.discretize(boxed.system, "ddr", 1))
    assert a is not b
    assert TransitionOCP(a, first.problem, 12).solver is TransitionOCP(b, boxed.problem, 12).solver
    assert TransitionOCP(a, first.problem, 12).solver is not TransitionOCP(a, first.problem, 14).solver


def test_a_long_horizon_gets_a_random_rest_on_m_instead_of_white_noise():
    """Beyond starts.RANDOM_STARTS_UP_TO the portfolio's random start rests at a seeded random point of
    M (on M to the nearest-point solve's tolerance), reproducibly; shorter horizons keep their
    RANDOM_STARTS white-noise starts in V and NEAR_RANDOM_STARTS more in the box of the ends."""
    from phverify.numeric.geometry import derive_manifold
    from phverify.properties.turnpike import horizon_starts
    from phverify.run.pipeline import default_region
    case = phverify.load_case("cases/nonlinear_pendulum_like.py")
    model = phverify.discretize(case.system, "ddr", 1)
    compiled, V = compile_model(model), default_region(case)

    class Context:           # what horizon_starts reads of a SchemeContext
        pass
    ctx = Context()
    ctx.compiled, ctx.model, ctx.problem, ctx.region = compiled, model, case.problem, V

    def names_and_rest(N, seed):
        ctx.manifold = derive_manifold(model)    # fresh: its nearest-point anchors grow with every solve
        ocp = TransitionOCP(compiled, case.problem, N)
        guesses = dict(horizon_starts(ctx, ocp, None, None, np.random.default_rng(0), np.random.default_rng(seed),
                                      np.random.default_rng(1), np.zeros(2)))
        return guesses, ocp
    long, ocp = names_and_rest(starts.RANDOM_STARTS_UP_TO + 1, 3)
    assert "random-rest-1" in long and not any(k.startswith("random-") and k != "random-rest-1" for k in long)
    X, U = long["random-rest-1"]
    point = X[1]
    assert np.all(X[1:-1] == point) and ctx.manifold.distance(point[None])[0] < 1e-8
    np.testing.assert_array_equal(X[0], ocp.x0)
    np.testing.assert_array_equal(X[-1], ocp.xN)
    again, _ = names_and_rest(starts.RANDOM_STARTS_UP_TO + 1, 3)
    np.testing.assert_array_equal(again["random-rest-1"][0], X)
    short, ocp = names_and_rest(starts.RANDOM_STARTS_UP_TO, 3)
    assert "random-rest-1" not in short
    assert [k for k in short if k.startswith("random-")] == (
        [f"random-{i + 1}" for i in range(starts.RANDOM_STARTS)]
        + [f"random-near-{i + 1}" for i in range(starts.NEAR_RANDOM_STARTS)])
    lower, upper = starts.endpoint_box(ocp.x0, ocp.xN)           # the near starts' states lie in the ends' box
    for i in range(starts.NEAR_RANDOM_STARTS):
        X = short[f"random-near-{i + 1}"][0]
        assert np.all(X >= lower) and np.all(X <= upper)
    np.testing.assert_array_equal(lower, np.minimum(ocp.x0, ocp.xN) - starts.ENDPOINT_MARGIN)
