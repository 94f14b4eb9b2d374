"""The structured QP's optima against a 400-bit ball-arithmetic solve of the same DT-OCP, written
from the formulas (tests/independent.py): a solve reported successful is accurate to the 1e-7
relative cost tolerance the turnpike verdicts assume, and a transfer that double precision cannot
resolve (a chain of 20 masses driven at one end, measured error 3.5e-3) is flagged, not passed off."""
import pytest
from independent import high_precision_qp_optimum

import phverify
from phverify.examples import mass_spring_damper_chain
from phverify.ocp.interior_point import COST_ACCURACY, INACCURATE
from phverify.ocp.linear_qp import LinearQP


def chain_transfer(masses, scheme, N):
    system = mass_spring_damper_chain(masses, wall=True)
    x0 = [0] * system.n
    x0[0] = 1                                        # mass 1 displaced, back to rest
    problem = phverify.TransitionProblem(x0=x0, xN=[0] * system.n, u_max=None, horizons=(N,))
    model = phverify.discretize(system, scheme, 1)
    reference = high_precision_qp_optimum(system, scheme, 1, x0, problem.xN, N)
    assert float(reference.rad()) < 1e-15           # the ball is tight: a reference, not an estimate
    return LinearQP(model).solve(problem, N), float(reference.mid())


@pytest.mark.parametrize("scheme", ["ddr", "midpoint"])
@pytest.mark.parametrize("masses,N,well_conditioned", [(3, 10, True), (6, 24, True), (10, 40, True), (10, 80, True),
                                                       (15, 80, False)])
def test_a_successful_solve_is_accurate(masses, N, well_conditioned, scheme):
    """Well-conditioned transfers (measured errors <= 1.2e-11 relative) must succeed; at 15 masses
    (errors ~3e-5) a success would have to be accurate, and a flag must carry its estimate."""
    solution, reference = chain_transfer(masses, scheme, N)
    if well_conditioned:
        assert solution.success, solution.status
    if solution.success:
        assert abs(solution.cost - reference) <= COST_ACCURACY * (1 + abs(reference)), (solution.cost, reference)
    else:
        assert solution.status == INACCURATE and solution.cost_error > 0


def test_double_precision_failure_is_flagged():
    """Today's solver cannot reach 1e-7 on this transfer (the multipliers reach 4e6). Should a more
    accurate method land, this test fails on its first assertion and must become a success check."""
    solution, reference = chain_transfer(20, "ddr", 80)
    assert abs(solution.cost - reference) > COST_ACCURACY * (1 + abs(reference))
    assert not solution.success and solution.status == INACCURATE
    assert solution.cost_error >= 0.1 * abs(solution.cost - reference)
