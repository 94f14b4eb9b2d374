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
