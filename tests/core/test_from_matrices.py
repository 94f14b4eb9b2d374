"""PHSystem.from_matrices: numeric matrices in (numpy, scipy.sparse, nested lists), exact inside."""
from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse
import sympy as sp

import phverify

CASE = phverify.load_case("cases/paper_example_1.py")
J = [[0, 0, 1], [0, 0, -1], [-1, 1, 0]]          # Example 1, as written in the case file
R = [[1, -1, 0], [-1, 1, 0], [0, 0, 0]]
B = [[1], [0], [0]]


@pytest.mark.parametrize("convert", [
    lambda M: M,                                             # nested lists
    np.array,                                                # numpy integers
    lambda M: scipy.sparse.csr_matrix(np.array(M)),          # scipy.sparse
    lambda M: np.array(M, dtype=float),                      # floats that are integers
], ids=["lists", "numpy", "sparse", "floats"])
def test_the_same_system_as_the_case_file_whatever_the_container(convert):
    system = phverify.PHSystem.from_matrices(convert(J), convert(R), convert(np.eye(3).tolist()), convert(B))
    assert system.states == sp.symbols("x1:4", real=True)
    for key in ("J", "R", "Q", "B"):
        assert getattr(system, key) == getattr(CASE.system, key)
    ours = phverify.discretize(system, "ddr", 1).linear
    theirs = phverify.discretize(CASE.system, "ddr", 1).linear
    assert (ours.A, ours.Bd, ours.W) == (theirs.A, theirs.Bd, theirs.W)     # exact rational maps


def test_floats_and_fractions_stay_exact():
    system = phverify.PHSystem.from_matrices(np.array([[0, 0.5], [-0.5, 0]]), [[Fraction(1, 10), 0], [0, 0]],
                                             [[1, 0], [0, 2]], [1, 0], state_names=("q", "p"))
    assert system.J[0, 1] == sp.Rational(1, 2) and system.R[0, 0] == sp.Rational(1, 10)
    assert system.state_labels == ("q", "p") and system.B.shape == (2, 1)


def test_params_in_matrix_entries_are_substituted_and_varied_by_with_params():
    """Example 1 with its damping as a param r (R = r [[1, -1, 0], [-1, 1, 0], [0, 0, 0]]): at r = 1 the
    case file's system; with_params(r=2) doubles R, exactly, and leaves the rest alone."""
    r = sp.Symbol("r")
    system = phverify.PHSystem.from_matrices(J, [[r * v for v in row] for row in R], np.eye(3, dtype=int), B,
                                             params={r: 1})
    for key in ("J", "R", "Q", "B"):
        assert getattr(system, key) == getattr(CASE.system, key)
    doubled = system.with_params({"r": 2})
    assert doubled.R == 2 * CASE.system.R and doubled.J == CASE.system.J and doubled.params == {r: 2}


def test_a_wrong_shape_is_refused_in_one_line():
    with pytest.raises(phverify.DimensionError) as info:
        phverify.PHSystem.from_matrices(np.zeros((3, 3)), np.zeros((2, 2)), np.eye(3), np.ones((3, 1)))
    assert "\n" not in str(info.value) and "R" in str(info.value)


def test_an_indefinite_q_from_matrices_is_refused_by_validation():
    system = phverify.PHSystem.from_matrices([[0, 1], [-1, 0]], [[0, 0], [0, 1]], [[1, 0], [0, -1]], [[1], [0]])
    with pytest.raises(phverify.StructureError):
        phverify.run.validation.validate(system, phverify.core.region.Box.around([], 2), 0)


def test_the_100_state_two_input_example_is_declared_exactly_from_numpy_matrices():
    """examples/msd_chain_100.py (issue scale: a case built from matrices at n = 100, m = 2): its
    integer and Fraction entries arrive as exact rationals, and the structure is proved."""
    from pathlib import Path

    import sympy as sp

    from phverify import check
    from phverify.core.findings import Status
    path = Path(__file__).resolve().parents[2] / "examples" / "msd_chain_100.py"
    result = check(path, checks=["structure"], schemes=["ddr"])
    system = result.case.system
    assert (system.n, system.m) == (100, 2)
    assert system.Q[0, 0] == 8 and system.Q[0, 1] == -4 and system.Q[60, 60] == sp.Rational(1, 4)
    assert system.R[55, 55] == sp.Rational(1, 2) and system.B[50, 0] == 1 and system.B[51, 1] == 1
    assert len(result.structure) >= 7 and all(f.status is Status.PROVED for f in result.structure)


def test_a_numpy_float_scalar_is_read_as_the_decimal_it_prints_as():
    """np.float64 subclasses float but prints as 'np.float64(0.1)': it must still mean 1/10."""
    import numpy as np
    import sympy as sp

    from phverify.core.qq import to_exact
    assert to_exact(np.float64(0.1)) == sp.Rational(1, 10) == to_exact(0.1)


@pytest.mark.slow
def test_the_1000_state_rcl_ladder_example_is_declared_exactly_from_sparse_float_matrices():
    """examples/rcl_ladder_1000.py (issue scale: an RCL ladder with n ~ 1000 built from matrices): its
    scipy.sparse float entries arrive as the rationals they print as, the interconnection is skew,
    and the structure is proved (about 15 s)."""
    from pathlib import Path

    import sympy as sp

    from phverify import check
    from phverify.core.findings import Status
    path = Path(__file__).resolve().parents[2] / "examples" / "rcl_ladder_1000.py"
    result = check(path, checks=["structure"], schemes=["ddr"])
    system = result.case.system
    assert (system.n, system.m) == (1000, 1)
    assert system.R[1, 1] == sp.Rational(1, 10) and system.R[998, 998] == sp.Rational(1, 2)
    assert system.Q[0, 0] == 4 and system.Q[1, 1] == 2 and system.B[1, 0] == 1
    assert system.J[0, 1] == 1 and system.J[3, 0] == 1 and system.J[0, 3] == -1
    assert all(f.status is Status.PROVED for f in result.structure)
