"""The DT-OCP of the zero-order-hold model (:mod:`phverify.schemes.zoh`): float matrices, so
it is solved by the structured QP of :mod:`phverify.ocp.linear_qp`, with IPOPT on a direct
transcription as the fallback."""
from __future__ import annotations

from phverify.core.model import TransitionProblem
from phverify.ocp.linear_qp import LinearQP
from phverify.ocp.solution import OCPSolution
from phverify.ocp.transcription import ipopt_linear_qp
from phverify.schemes.zoh import ZOHModel


def solve(model: ZOHModel, problem: TransitionProblem, horizon: int, timeout: float | None = None) -> OCPSolution:
    """The DT-OCP of the exact model (min sum_k z_k^T S z_k, x_0, x_N fixed, input/state bounds) by the
    structured convex QP solver of phverify.ocp.linear_qp (the same solver ``solve_ocp`` uses for linear models);
    IPOPT on a direct transcription decides when that solver does not report success or the bounds
    differ per component (which phverify.ocp.linear_qp does not take)."""
    if not isinstance(problem.u_max, tuple) and not isinstance(problem.x_max, tuple):
        sol = LinearQP(model).solve(problem, horizon, timeout=timeout)
        if sol.success:
            return sol
    return ipopt_linear_qp(model.Ad, model.Bd, model.S, problem, horizon, timeout)
