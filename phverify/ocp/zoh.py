"""The DT-OCP of the zero-order-hold model (:mod:`phverify.schemes.zoh`): float matrices, so
it is solved by the structured QP of :mod:`phverify.ocp.linear_qp`, with IPOPT on a direct
transcription as the fallback."""
from __future__ import annotations

from phverify.core.model import TransitionProblem
from phverify.ocp.linear_qp import LinearQP, settled, uniform_bounds
from phverify.ocp.solution import OCPSolution
from phverify.ocp.transcription import ipopt_linear_qp
from phverify.schemes.zoh import ZOHModel


def solve(model: ZOHModel, problem: TransitionProblem, horizon: int, timeout: float | None = None) -> OCPSolution:
    """The DT-OCP of the exact model (min sum_k z_k^T S z_k, x_0, x_N fixed, input/state bounds) by the
    structured convex QP solver of phverify.ocp.linear_qp (the same solver ``solve_ocp`` uses for linear models);
    IPOPT on a direct transcription decides when that solver does not report success or the bounds
    differ per component (which phverify.ocp.linear_qp does not take) — except for an optimum the
    structured QP flags Inaccurate_Solution: IPOPT in double precision is no more accurate, so that
    verdict stands."""
    if uniform_bounds(problem):
        sol = LinearQP(model).solve(problem, horizon, timeout=timeout)
        if settled(sol):
            return sol
    return ipopt_linear_qp(model.Ad, model.Bd, model.S, problem, horizon, timeout)
