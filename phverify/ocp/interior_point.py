"""What the two structured QP solvers of a linear DT-OCP share (phverify.ocp.linear_qp: banded,
dense in n; phverify.ocp.step_qp: sparse step coordinates): the tolerances of the proximal Newton
steps and of the Mehrotra predictor-corrector loop, the fraction-to-boundary step rule and the
a posteriori cost-error estimate that decides whether a solve is accurate enough to report."""
from __future__ import annotations

import numpy as np

MAX_ITERATIONS = 80
FRACTION_TO_BOUNDARY = 0.995
PROXIMAL = 1e-11             # rho on the inputs, relative to the largest Hessian entry
REFINEMENT_STEPS = 1         # iterative refinement of each solve against its own matrix
PROXIMAL_STEPS = 40          # proximal Newton steps of the equality-constrained problem at most
STEP_TOLERANCE = 1e-10       # relative size of the last proximal step that ends them
COST_TOLERANCE = 1e-11       # or: two steps in a row changed the objective by less (relative to 1 + H(x0) + H(xN))
TOLERANCE = 1e-10            # relative residuals and complementarity
COST_ACCURACY = 1e-7         # relative: a solution whose estimated cost error (cost_error) could exceed it,
ERROR_SAFETY = 100.0         # the estimate times ERROR_SAFETY, is not a success
DIVERGING = 1e20             # iterates beyond this (IPOPT's diverging_iterates_tol) end a solve as
DIVERGED = "Diverging_Iterates"      # this status (an infeasible bound, typically, which no iteration certifies)
INACCURATE = "Inaccurate_Solution"   # its status (no fallback: an NLP engine in double precision is no more accurate)


def cost_error(multipliers: np.ndarray, defects: np.ndarray) -> float:
    """An a posteriori estimate of |cost - optimum|: sum |lambda| . |defect|, the dynamics' residual
    weighted by its multipliers (the first-order change of the optimal value when the constraints
    move by the residual). Not a bound: on mass-spring chains of 3-20 masses it was 0.03-20x the
    error measured against a 400-bit solve (hence ERROR_SAFETY). It grows where reaching x_N is
    ill-conditioned: the multipliers reach 10^6 on a chain of 20 masses driven at one end."""
    return float(np.abs(multipliers * defects).sum())


def too_inaccurate(error: float, cost: float) -> bool:
    """Whether the estimated cost error could exceed COST_ACCURACY relative to the cost."""
    return ERROR_SAFETY * error > COST_ACCURACY * (1.0 + abs(cost))


def judged(status: str, violation: float, bound_violation: float, scale: float, cost: float,
           error: float) -> tuple[str, bool]:
    """(status, success) of a finished solve: "Solve_Succeeded" stands only with the dynamics and
    bound residuals below 1e-8 of the trajectory's ``scale`` (else "Residual_Too_Large") and an
    estimated cost error within COST_ACCURACY (else INACCURATE)."""
    success = status == "Solve_Succeeded" and violation <= 1e-8 * scale and bound_violation <= 1e-8 * scale
    if status == "Solve_Succeeded" and not success:
        status = "Residual_Too_Large"
    if success and too_inaccurate(error, cost):
        success, status = False, INACCURATE
    return status, success


def max_step(s, ds, mask) -> float:
    """Largest a with s + a ds >= 0 on mask (inf if no component decreases)."""
    neg = mask & (ds < 0)
    if not np.any(neg):
        return np.inf
    return float(np.min(-s[neg] / ds[neg]))
