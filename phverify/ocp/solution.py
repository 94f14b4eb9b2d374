"""The result of one DT-OCP solve and what to say when a solve fails: one place for the
solution type, the failure exception and the advice tables keyed by IPOPT's return status."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phverify.core.errors import SolverError


@dataclass
class OCPSolution:
    x: np.ndarray          # (N + 1, n)
    u: np.ndarray          # (N, m)
    cost: float
    status: str            # IPOPT's return status
    success: bool
    iterations: int
    constraint_violation: float
    seconds: float
    start: str = "cold"

    @property
    def horizon(self) -> int:
        return self.u.shape[0]

    def summary(self) -> dict:
        return {"N": self.horizon, "cost": self.cost, "status": self.status, "success": self.success,
                "iterations": self.iterations, "constraint_violation": self.constraint_violation,
                "start": self.start}   # wall time is reported in the run section, not here (reproducibility)


class OCPFailure(SolverError):
    """No start of the DT-OCP ended with IPOPT's success; ``solution`` is the least infeasible attempt."""

    def __init__(self, problem: str, fix: str, solution: OCPSolution):
        super().__init__(problem, fix)
        self.solution = solution


SOLVER_ADVICE = {
    "Infeasible_Problem_Detected": "the target may be unreachable under the bounds: raise u_max or x_max, "
                                   "lengthen the horizon, or move x_N",
    "Maximum_WallTime_Exceeded": "raise --timeout",
    "Maximum_CpuTime_Exceeded": "raise --timeout",
    "Maximum_Iterations_Exceeded": "the solve needs more iterations: try other horizons or scale the problem",
}


def advice(status: str) -> str:
    return SOLVER_ADVICE.get(status, "try other horizons, bounds or --timeout")



IPOPT_ADVICE = {
    "infeasible": "IPOPT found no transition satisfying the constraints: x_N may be unreachable in N steps under the "
                  "bounds; raise u_max (or x_max), drop the shortest horizons, or choose a reachable x_N",
    "time": "the solves hit the --timeout wall-clock limit; raise --timeout or drop the largest horizons "
            "(--horizons ...)",
    "iterations": "IPOPT hit its iteration limit; drop the largest horizons (--horizons ...), bound the states "
                  "(x_max=...) or scale the model so that its entries are of moderate size",
    "numerical": "IPOPT broke down numerically (the model may be undefined or badly scaled along the iterates); "
                 "bound the states (x_max=...) or change x0, xN, the horizons",
}


def solver_advice(statuses: list[str]) -> str | None:
    """Advice that matches why OCP solves failed, from the IPOPT return statuses of the failed
    solves (infeasible vs time vs iteration limit); None when no solve failed."""
    if not statuses:
        return None
    text = " ".join(statuses).lower()
    if "infeasible" in text:
        kind = "infeasible"
    elif "walltime" in text or "cputime" in text or "time" in text:
        kind = "time"
    elif "iteration" in text:
        kind = "iterations"
    else:
        kind = "numerical"
    return f"{IPOPT_ADVICE[kind]} (IPOPT: {', '.join(dict.fromkeys(statuses))})"
