"""phverify's best of K starts against an independent 24-start IPOPT solve (plain CasADi Opti, the
DDR written from docs/design.md) on a nonlinear system nobody tuned the start portfolio on:
n = 3, a rank-1 non-polynomial damping R(x) = diag(0, 0, 1/2 + exp(-x1^2)), quadratic H."""
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from independent import ddr_maps_casadi, opti_multistart

import phverify
from phverify.ocp.transcription import ENGINES
from phverify.properties import turnpike
from phverify.run.case import Case
from phverify.run.options import Options
from phverify.run.pipeline import analyse_case

HORIZONS = (5, 10, 20)
J = np.array([[0, 1, 1], [-1, 0, 0], [-1, 0, 0]], dtype=float)
Q = np.diag([1.0, 2.0, 1.0])
B = np.array([[1.0], [0.0], [0.0]])
X0, XN, U_MAX = (1.0, -1.0, 0.5), (-0.5, 0.5, 0.0), 4.0


def untuned_case() -> Case:
    """The system as a phverify case (Proposition 7's explicit DDR: quadratic H, mean-value gradient)."""
    x1, x2, x3 = sp.symbols("x1 x2 x3")
    system = phverify.PHSystem(states=(x1, x2, x3), J=J.astype(int).tolist(),
                               R=sp.diag(0, 0, sp.Rational(1, 2) + sp.exp(-x1**2)), Q=[[1, 0, 0], [0, 2, 0], [0, 0, 1]],
                               B=[[1], [0], [0]], name="untuned: n = 3, rank-1 exp damping")
    problem = phverify.TransitionProblem(x0=X0, xN=XN, u_max=U_MAX, horizons=HORIZONS)
    return Case(Path("untuned_rank1_exp.py"), system, problem)


def independent_maps():
    """The same DDR, written in CasADi from the formulas alone."""
    def R(x):
        return ca.diag(ca.vertcat(0, 0, 0.5 + ca.exp(-x[0] ** 2)))
    return ddr_maps_casadi(lambda x: ca.DM(J), R, Q, B, 1.0)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.slow
def test_best_of_k_matches_an_independent_24_start_solve(engine):
    result = analyse_case(untuned_case(), Options.build(schemes=("ddr",), checks=("turnpike",), exact_horizons=True,
                                                        engine=engine))
    sweep = turnpike.sweep_of(result.finding("ddr", turnpike.NAME))
    assert sweep is not None and sweep.horizons == list(HORIZONS)
    assert {r.best.engine for r in sweep.results} == {engine}
    step, stage = independent_maps()
    for r in sweep.results:
        assert r.best.success, (r.N, r.best.status)
        # the reported optimum is a feasible trajectory of the independent dynamics with the reported cost
        X, U = r.best.x, r.best.u
        defects = [np.abs(np.array(step(X[k], U[k])).ravel() - X[k + 1]).max() for k in range(r.N)]
        assert max(defects) < 1e-7, r.N
        assert float(sum(stage(X[k], U[k]) for k in range(r.N))) == pytest.approx(r.best.cost, abs=1e-8)
        theirs, solved = opti_multistart(step, stage, X0, XN, U_MAX, r.N)
        assert solved > 0, r.N
        assert r.best.cost <= theirs + 1e-6, (r.N, r.best.cost, theirs, r.best.start)

