"""The DT-OCP's two NLP engines (phverify.ocp.transcription): IPOPT in its reference layout and
fatrop in the stage layout. Independent truth: the structured QP's global optimum of a convex
linear DT-OCP (itself tested against a dense KKT solve), the KKT property of a local optimum
(the other engine started at it stays there), the dynamics and ends of the returned trajectory
recomputed here, and the energy balance (cost = H(x_N) - H(x_0) + sum d >= the energy bound)."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phverify import discretize, load_case
from phverify.core.errors import DeclarationError
from phverify.core.model import TransitionProblem
from phverify.numeric.compile import batch
from phverify.numeric.implicit import compile_model
from phverify.ocp import starts
from phverify.ocp.linear_qp import solve_linear_ocp
from phverify.ocp.solution import OCPSolution
from phverify.ocp.transcription import MultiStart, TransitionOCP, best_of, cross_checked, energy_lower_bound
from phverify.run.options import Options
from phverify.strategies import linear_ph_systems

CASES = Path(__file__).resolve().parents[2] / "cases"


def replay(compiled, sol: OCPSolution) -> float:
    """max |x_{k+1} - f(x_k, u_k)| recomputed from the model's step function."""
    nxt = batch(compiled.step, sol.x[:-1], sol.u)
    return float(np.abs(nxt - sol.x[1:]).max())


@given(linear_ph_systems(n=st.integers(1, 3), m=st.integers(1, 2), dissipative=True), st.integers(2, 9))
@settings(deadline=None, max_examples=8)
def test_fatrop_reaches_the_convex_optimum_of_a_linear_dt_ocp(system, N):
    model = discretize(system, "ddr", 1)
    n = model.n
    problem = TransitionProblem(x0=tuple([1.0] * n), xN=tuple([0.0] * n), u_max=None, horizons=(N,))
    reference = solve_linear_ocp(model, problem, N)
    if not reference.success:
        return   # unreachable in N steps: nothing to compare (the reachability tests cover this)
    compiled = compile_model(model)
    sol = TransitionOCP(compiled, problem, N, solver="ipopt", engine="fatrop").solve()
    assert sol.engine == "fatrop" and sol.success, sol.status
    assert sol.cost == pytest.approx(reference.cost, rel=1e-7, abs=1e-8)
    np.testing.assert_allclose(sol.x[0], problem.x0, atol=1e-9)
    np.testing.assert_allclose(sol.x[-1], problem.xN, atol=1e-9)
    assert replay(compiled, sol) < 1e-8


@pytest.mark.parametrize("engine", ["ipopt", "fatrop"])
def test_pack_and_unpack_are_inverse_in_both_layouts(engine):
    for name in ("paper_example_2.py", "duffing_oscillator.py"):    # explicit and implicit (Definition 5)
        case = load_case(CASES / name)
        compiled = compile_model(discretize(case.system, "ddr", case.step))
        ocp = TransitionOCP(compiled, case.problem, 7, engine=engine)
        rng = np.random.default_rng(1)
        X, U = rng.standard_normal((8, ocp.n)), rng.standard_normal((7, ocp.m))
        A = rng.standard_normal((7, ocp.n)) if ocp.implicit else None
        w = ocp.pack(X, U, A)
        assert w.size == ocp.solver.size1_in(0)
        X2, U2 = ocp.unpack(w)
        np.testing.assert_array_equal(X2, X)
        np.testing.assert_array_equal(U2, U)
        lower, upper = ocp.unpack(ocp.lbw), ocp.unpack(ocp.ubw)
        np.testing.assert_array_equal(lower[0][0], case.problem.x0)
        np.testing.assert_array_equal(upper[0][-1], case.problem.xN)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper_example_2.py", "duffing_oscillator.py"])
def test_a_fatrop_optimum_is_a_kkt_point_for_ipopt_and_satisfies_the_energy_balance(name):
    case = load_case(CASES / name)
    compiled = compile_model(discretize(case.system, "ddr", case.step))
    N = 20
    ocp = TransitionOCP(compiled, case.problem, N, engine="fatrop")
    x0, xN = np.asarray(case.problem.x0, float), np.asarray(case.problem.xN, float)
    ours = best_of(ocp, [("zero", starts.zero(N, x0, xN, 1))],
                   energy_lower_bound(compiled, case.problem.x0, case.problem.xN), cross_check=True)
    sol = ours.best
    assert sol.success and replay(compiled, sol) < 1e-7
    assert sol.cost >= ours.lower_bound - 1e-9
    assert ours.cross_check is not None and ours.cross_check.engine == "ipopt" and ours.cross_check.success
    assert ours.cross_check.cost == pytest.approx(sol.cost, rel=1e-6, abs=1e-8)
    H0, HN = float(compiled.H(sol.x[0])), float(compiled.H(sol.x[-1]))
    d = float(batch(compiled.dissipation, sol.x[:-1], sol.u).sum())
    assert sol.cost == pytest.approx(HN - H0 + d, rel=1e-7, abs=1e-8)


def test_cross_check_keeps_the_lower_cost_and_records_the_disagreement():
    case = load_case(CASES / "paper_example_2.py")
    compiled = compile_model(discretize(case.system, "ddr", case.step))
    N = 10
    ocp = TransitionOCP(compiled, case.problem, N, engine="ipopt")
    X, U = starts.zero(N, ocp.x0, ocp.xN, 1)
    # IPOPT's optimum with its recorded cost raised by 1 poses as a poor best start: fatrop, started
    # at the same trajectory, finds its true cost, 1 lower, which must replace it
    poor = dataclasses.replace(ocp.solve((X, U), "zero"), start="poor")
    poor = dataclasses.replace(poor, cost=poor.cost + 1.0)
    checked = cross_checked(ocp, MultiStart(poor, [poor], -np.inf, False))
    assert checked.cross_check is not None and checked.cross_check.engine == "fatrop"
    assert checked.cross_check.improved
    assert checked.best.engine == "fatrop" and checked.best.cost < poor.cost - 0.5
    assert checked.attempts[-1] is checked.best and checked.starts_summary()["cross_check"]["improved"] is True


def test_engine_options_are_refused_in_one_line():
    with pytest.raises(DeclarationError, match="not an engine"):
        Options.build(engine="snopt")
    with pytest.raises(DeclarationError, match="no wall-clock limit"):
        Options.build(engine="fatrop", timeout=5.0)
    case = load_case(CASES / "paper_example_2.py")
    compiled = compile_model(discretize(case.system, "ddr", case.step))
    with pytest.raises(ValueError, match="engine must be one of"):
        TransitionOCP(compiled, case.problem, 5, engine="snopt")
