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
    engine: str = "ipopt"  # which solver produced it: "ipopt", "fatrop" or "linear_qp"
    cost_error: float = float("nan")   # the engine's a posteriori estimate of |cost - optimum| (nan: none)

    @property
    def horizon(self) -> int:
        """N, the number of steps."""
        return self.u.shape[0]

    def summary(self) -> dict:
        """The solve as JSON (no wall time: that goes to the run section)."""
        return {"N": self.horizon, "cost": self.cost, "status": self.status, "success": self.success,
                "iterations": self.iterations, "constraint_violation": self.constraint_violation,
                "start": self.start, "engine": self.engine,     # wall time goes to the run section (reproducibility)
                **({"cost_error": self.cost_error} if np.isfinite(self.cost_error) else {})}


class OCPFailure(SolverError):
    """No start of the DT-OCP ended with IPOPT's success; ``solution`` is the least infeasible attempt."""

    def __init__(self, problem: str, fix: str, solution: OCPSolution):
        super().__init__(problem, fix)
        self.solution = solution


@dataclass(frozen=True)
class Advice:
    """What to do about one kind of solver failure: ``short`` is appended to a finding's
    evidence for the IPOPT ``statuses`` listed; ``full`` is the command line's and the JSON's
    advice for a sweep whose failed solves are of this kind."""

    statuses: tuple[str, ...]
    short: str
    full: str


ADVICE = {
    "infeasible": Advice(
        ("Infeasible_Problem_Detected",),
        "the target may be unreachable under the bounds: raise u_max or x_max, lengthen the horizon, or move x_N",
        "IPOPT found no transition satisfying the constraints: x_N may be unreachable in N steps under the "
        "bounds; raise u_max (or x_max), drop the shortest horizons, or choose a reachable x_N"),
    "diverging": Advice(
        ("Diverging_Iterates", "linear_qp: Diverging_Iterates"),
        "the iterates diverged: x_N may be unreachable in N steps under the bounds; raise u_max or lengthen the "
        "horizon",
        "the solver's iterates grew beyond 1e20: under the bounds x_N is likely unreachable in N steps (which "
        "no iterate certifies); raise u_max (or x_max), drop the shortest horizons, or choose a reachable x_N"),
    "time": Advice(
        ("Maximum_WallTime_Exceeded", "Maximum_CpuTime_Exceeded"),
        "raise --timeout",
        "the solves hit the --timeout wall-clock limit; raise --timeout or drop the largest horizons "
        "(--horizons ...)"),
    "iterations": Advice(
        ("Maximum_Iterations_Exceeded",),
        "the solve needs more iterations: try other horizons or scale the problem",
        "IPOPT hit its iteration limit; drop the largest horizons (--horizons ...), bound the states "
        "(x_max=...) or scale the model so that its entries are of moderate size"),
    "inaccurate": Advice(
        ("Inaccurate_Solution", "linear_qp: Inaccurate_Solution"),
        "the double-precision optimum is not accurate enough (an ill-conditioned transfer): lengthen the "
        "horizon, actuate more states or move x_N",
        "the structured QP's optimum carries an estimated cost error above 1e-7 relative (the dynamics' "
        "residual weighted by multipliers of up to 1e6 and more): reaching x_N is ill-conditioned in double "
        "precision, e.g. a long chain driven at one end near its shortest horizon; lengthen the horizons, "
        "actuate more states, or choose x_N closer to the free motion"),
    "numerical": Advice(
        (),
        "try other horizons, bounds or --timeout",
        "IPOPT broke down numerically (the model may be undefined or badly scaled along the iterates); "
        "bound the states (x_max=...) or change x0, xN, the horizons"),
}


def advice(status: str) -> str:
    """The short advice for one IPOPT return status (appended to evidence)."""
    return next((a.short for a in ADVICE.values() if status in a.statuses), ADVICE["numerical"].short)


def failure_kind(statuses: list[str]) -> str:
    """The kind of failure (a key of ADVICE) that a list of IPOPT statuses shows, the most
    actionable first: infeasible, inaccurate, diverging, then time, then iterations, else numerical."""
    text = " ".join(statuses).lower()
    if "infeasible" in text:
        return "infeasible"
    if "inaccurate" in text:
        return "inaccurate"
    if "diverging" in text:
        return "diverging"
    if "walltime" in text or "cputime" in text or "time" in text:
        return "time"
    if "iteration" in text:
        return "iterations"
    return "numerical"


def solver_advice(statuses: list[str]) -> str | None:
    """Advice that matches why OCP solves failed, from the IPOPT return statuses of the failed
    solves (infeasible vs time vs iteration limit); None when no solve failed."""
    if not statuses:
        return None
    by = "solver" if any(s.startswith("linear_qp") for s in statuses) else "IPOPT"
    return f"{ADVICE[failure_kind(statuses)].full} ({by}: {', '.join(dict.fromkeys(statuses))})"
