"""Closed-loop energy-optimal MPC (the paper's stated future work), verified per scheme.

The loop (:mod:`phverify.ocp.receding`) runs K steps for every horizon N of the case's
:class:`~phverify.MPCProblem`. Measured per N: recursive feasibility, the closed-loop cost
J_cl = sum_k l(x_k, u_k), the open-loop optimum V_K of x_0 -> x_K in the same K steps and the
excess e(N) = J_cl - V_K (>= 0 up to tolerance: the closed-loop trajectory is itself an
admissible open-loop transition), the energy identity J_cl = H(x_K) - H(x_0) + sum_k d(x_k, u_k),
dist(x_k, M), the neighbourhood the loop settles in (the largest dist over the second half of the
run) and the error at x_K (against x_s with "equality", against the origin with "none").

What the theory predicts. With strict dissipativity w.r.t. M (Theorem 9) and the turnpike
(Theorem 15), economic MPC without terminal conditions is practically asymptotically stable
with a neighbourhood that shrinks as N grows, and near-optimal (Grüne 2013); with the terminal
equality z_N = x_s at a zero-cost steady state, strict dissipativity gives asymptotic stability
(Angeli, Amrit and Rawlings 2012) and recursive feasibility (the shifted solution closed with u_s
is admissible). Where Theorem 9's hypotheses fail (the midpoint rule: the dissipation depends on
u) no result predicts anything, and the finding is an observation.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import sympy as sp

from phverify.core.errors import DeclarationError
from phverify.core.findings import Finding, Status
from phverify.core.model import MPCProblem
from phverify.ocp.receding import (
    ClosedLoopRun,
    energy_identity_residual,
    first_input_unique,
    open_loop_reference,
    receding_horizon,
)
from phverify.properties.spec import PropertySpec, SchemeContext, theorem_9_hypotheses

if TYPE_CHECKING:
    from phverify.numeric.geometry import Manifold

NAME = "mpc"
GROUP = "mpc"
COST_TOLERANCE = 1e-6       # relative: excess, growth of e(N) and of the settled neighbourhood
STEADY_TOLERANCE = 1e-9     # a nonlinear target: |f(x_s, u_s) - x_s| <= this (least squares in u)
RULE = ("near-optimal-and-feasible: every horizon whose first OCP is feasible stays feasible to the end of the run; "
        "the excess e(N) = J_cl - V_K is >= -tol (the closed loop is an admissible open-loop transition); and e(N) "
        "at the largest such N is <= tol or below e(N) at the smallest by more than tol (near-optimality as N "
        "grows, Grüne 2013). Failed only when a run with the terminal equality loses feasibility on a linear model "
        "(the shifted solution closed with u_s is admissible, so exact optima cannot lose it); the settled "
        "neighbourhood (max dist(x_k, M) over k >= K/2) is measured and fitted but not ruled on: at a fixed K a "
        "longer horizon lengthens the loop's transient, so it mixes transient and settled behaviour")


@dataclass(frozen=True)
class Target:
    """x_s with a steady input u_s (x_s = f(x_s, u_s)); ``zero_cost`` when l(x_s, u_s) = 0
    (a point of Proposition 11's S), and how that was established."""

    x: np.ndarray
    u: np.ndarray
    zero_cost: bool
    how: str

    def to_json(self) -> dict:
        return {"x": self.x.tolist(), "u": self.u.tolist(), "zero_cost": self.zero_cost, "decided": self.how}


@dataclass
class HorizonRun:
    """One horizon's closed loop with its reference and measurements."""

    N: int
    run: ClosedLoopRun
    open_loop_cost: float | None
    dist: np.ndarray
    energy_residual: float
    open_loop_x: np.ndarray | None = None     # the states of V_K's optimum
    energy_change: float = 0.0                # H(x_K) - H(x_0)

    @property
    def excess(self) -> float | None:
        return None if self.open_loop_cost is None else self.run.cost - self.open_loop_cost

    @property
    def settled(self) -> float:
        return float(self.dist[len(self.dist) // 2:].max())


@dataclass
class ClosedLoopStudy:
    """The payload of the mpc finding: the loop of every horizon for one scheme."""

    mpc: MPCProblem
    target: Target
    runs: list[HorizonRun]
    against: str                 # what target_error measures against: "target" or "origin"
    manifold: Manifold | None = None

    def target_errors(self) -> list[float]:
        ref = self.target.x if self.against == "target" else np.zeros_like(self.target.x)
        return [float(np.linalg.norm(r.run.x[-1] - ref)) for r in self.runs]

    def to_json(self) -> dict:
        runs = self.runs
        return {
            "horizons": [r.N for r in runs], "terminal": self.mpc.terminal, "steps": self.mpc.steps,
            "x0": list(self.mpc.x0), "target": self.target.to_json(), "target_error_against": self.against,
            "feasible": [r.run.feasible for r in runs], "failures": [r.run.failure for r in runs],
            "closed_loop_costs": [r.run.cost for r in runs], "open_loop_cost": [r.open_loop_cost for r in runs],
            "excess": [r.excess for r in runs], "final_dist": [float(r.dist[-1]) for r in runs],
            "settled_dist": [r.settled for r in runs], "target_error": self.target_errors(),
            "energy_identity_residuals": [r.energy_residual for r in runs],
            "stored_energy_change": [r.energy_change for r in runs],
            "trajectories": {str(r.N): {"x": r.run.x.tolist(), "u": r.run.u.tolist()} for r in runs},
        }


def steady_target(ctx: SchemeContext, mpc: MPCProblem) -> Target:
    """x_s for this scheme with its steady input, or DeclarationError: a target that is not a
    steady state of the scheme, or whose steady input violates the bounds, is bad input. Linear
    models decide exactly over QQ ((I - A) x_s = Bd u_s, the least-norm-free solution with free
    parameters 0); nonlinear ones by least squares in u to STEADY_TOLERANCE."""
    model, compiled = ctx.model, ctx.compiled
    point = mpc.target_of(model.scheme, model.n)
    x_s = np.array(point, dtype=float)
    where = f"MPCProblem.target {list(point)}"
    if np.any(np.abs(x_s) > mpc.state_bounds(model.n)):
        raise DeclarationError(f"{where} lies outside the state bound {mpc.x_max}", "move the target inside x_max")
    if model.linear is not None:
        u_s, zero = _linear_steady_input(model, point, where)
        how = "exactly (rational arithmetic)"
    else:
        u_s = _nonlinear_steady_input(compiled, x_s, model.m, where)
        zero = abs(float(compiled.stage_cost(x_s, u_s))) <= STEADY_TOLERANCE
        how = f"numerically (|f(x_s, u_s) - x_s| <= {STEADY_TOLERANCE:g})"
    bound = mpc.input_bounds(model.m)
    if np.any(np.abs(u_s) > bound * (1 + 1e-12)):
        raise DeclarationError(f"{where} needs the steady input u_s = {np.round(u_s, 6).tolist()}, outside the "
                               f"input bound", "raise u_max or choose a target whose steady input is admissible")
    return Target(x_s, u_s, zero, how)


def _linear_steady_input(model, point, where) -> tuple[np.ndarray, bool]:
    from phverify.core.qq import to_exact
    L = model.linear
    x = sp.Matrix([to_exact(v) for v in point])
    rhs = (sp.eye(model.n) - L.A) * x
    try:
        solution, params = L.Bd.gauss_jordan_solve(rhs)
    except ValueError:
        raise DeclarationError(f"{where} is not a steady state of the {model.scheme} model: (I - A) x_s is not "
                               "in the range of Bd", "choose a steady state (e.g. the origin, or a zero-cost "
                               "steady state of Proposition 11 listed by the steady_state check)") from None
    u = solution.subs({p: 0 for p in params})
    z = sp.Matrix.vstack(x, u)
    zero = sp.simplify((z.T * L.W * z)[0]) == 0 if getattr(L, "W", None) is not None else False
    return np.array([float(v) for v in u]), bool(zero)


def _nonlinear_steady_input(compiled, x_s: np.ndarray, m: int, where: str) -> np.ndarray:
    from scipy.optimize import least_squares
    fit = least_squares(lambda u: np.array(compiled.step(x_s, u)).ravel() - x_s, np.zeros(m), xtol=1e-15,
                        ftol=1e-15, gtol=1e-15)
    if not np.all(np.isfinite(fit.fun)) or np.max(np.abs(fit.fun)) > STEADY_TOLERANCE:
        raise DeclarationError(f"{where} is not a steady state of the {compiled.model.scheme} model (the best "
                               f"input leaves |f(x_s, u) - x_s| = {np.max(np.abs(fit.fun)):.3g})",
                               "choose a steady state of this scheme (e.g. the origin)")
    return np.asarray(fit.x, dtype=float)


def check(ctx: SchemeContext) -> Finding:
    mpc = ctx.mpc
    if mpc is None:
        return Finding(NAME, Status.SKIPPED, "the case declares no MPCProblem")
    target = steady_target(ctx, mpc)
    M, compiled = ctx.manifold, ctx.compiled
    runs = []
    for N in mpc.horizons:
        run = receding_horizon(compiled, mpc, N, target.x, target.u, ctx.engine, ctx.progress)
        reference = open_loop_reference(compiled, mpc, run, ctx.engine) if run.steps else None
        best = reference.best if reference is not None and reference.best.success else None
        dH = float(compiled.H(run.x[-1])) - float(compiled.H(run.x[0]))
        runs.append(HorizonRun(N, run, best.cost if best else None, M.distance(run.x),
                               energy_identity_residual(compiled, run), best.x if best else None, dH))
    study = ClosedLoopStudy(mpc, target, runs, "target" if mpc.terminal == "equality" else "origin", M)
    hypotheses, why = theorem_9_hypotheses(ctx)
    status, evidence, counterexample = decide(ctx, study)
    notes = _notes(study)
    details = dict(study.to_json(), rule=RULE, counterexample=counterexample)
    if hypotheses == "undecided":
        notes.insert(0, f"Whether the theory applies is undecided: {why}.")
    loose = [N for N in mpc.horizons if first_input_unique(ctx.model, N, mpc.terminal) is False]
    if loose:
        notes.append(f"The optimal first input is not unique at N = {loose} (the reduced Hessian of the OCP in the "
                     "inputs is singular along directions that move v_0; input bounds ignored): the closed loop there "
                     "depends on which optimum the solver returns, so another solver may give another closed-loop "
                     "cost.")
    return Finding(NAME, status, evidence, details, notes=notes, payload=study,
                   observation=why if hypotheses == "fail" else None,
                   result=predicting_result(mpc) if hypotheses == "hold" else None)


def decide(ctx: SchemeContext, study: ClosedLoopStudy) -> tuple[Status, str, dict | None]:
    """The verdict by :data:`RULE`, its evidence, and the counterexample of a failure."""
    runs, linear = study.runs, ctx.model.linear is not None
    started = [r for r in runs if r.run.steps > 0]
    table = "; ".join(_row(r) for r in runs)
    if not started:
        return Status.INCONCLUSIVE, f"no horizon's first OCP is feasible ({runs[0].run.failure})", None
    tol = COST_TOLERANCE * (1 + max(abs(r.run.cost) for r in started))
    lost = [r for r in started if not r.run.feasible]
    if lost:
        r = lost[0]
        if linear and study.mpc.terminal == "equality":
            example = {"scheme": ctx.model.scheme, "N": r.N, "x0": list(study.mpc.x0), "terminal": "equality",
                       "target": study.target.x.tolist(), "failure": r.run.failure}
            return Status.FAILED, f"recursive feasibility lost at N = {r.N}: {r.run.failure}", example
        return Status.INCONCLUSIVE, f"N = {r.N}: {r.run.failure}", None
    negative = [r for r in started if r.excess is not None and r.excess < -tol]
    if negative:
        r = negative[0]
        return Status.INCONCLUSIVE, (f"the closed loop beat the open-loop optimum at N = {r.N} (excess "
                                     f"{r.excess:.3g} < -{tol:.2g}): one of the optima is not optimal"), None
    unreferenced = [r.N for r in started if r.excess is None]
    if unreferenced:
        return Status.INCONCLUSIVE, f"no open-loop reference V_K was found for N = {unreferenced}", None
    first, last = started[0], started[-1]
    assert first.excess is not None and last.excess is not None, "checked above"
    skipped = [r.N for r in runs if r not in started]
    left_out = (f"; N = {skipped} left out (the first OCP is infeasible: too short a horizon under the bounds)"
                if skipped else "")
    feasible = f"recursively feasible over N = {[r.N for r in started]}"
    if last.excess <= tol:
        return Status.PASSED, (f"{feasible} and optimal to tol {tol:.2g} at N = {last.N} (e(N) = {last.excess:.3g})"
                               f"{left_out}; {table}"), None
    if len(started) < 2 or not last.excess < first.excess - tol:
        return Status.INCONCLUSIVE, (f"e(N) does not decrease from N = {first.N} ({first.excess:.4g}) to N = "
                                     f"{last.N} ({last.excess:.4g}) beyond tol {tol:.2g}{left_out}; {table}"), None
    return Status.PASSED, (f"{feasible} and near-optimal as N grows: e(N) falls from {first.excess:.4g} (N = "
                           f"{first.N}) to {last.excess:.4g} (N = {last.N}){left_out}; {table}"), None


def _row(r: HorizonRun) -> str:
    V = f"{r.open_loop_cost:.6g}" if r.open_loop_cost is not None else "n/a"
    excess = f"{r.excess:.4g}" if r.excess is not None else "n/a"
    return f"N={r.N}: J_cl {r.run.cost:.6g}, V_K {V}, e {excess}, settled dist {r.settled:.3g}"


def _notes(study: ClosedLoopStudy) -> list[str]:
    t = study.target
    notes = [f"Target x_s = {np.round(t.x, 6).tolist()} with steady input u_s = {np.round(t.u, 6).tolist()}, "
             f"a steady state {t.how}; " + ("a zero-cost steady state (Proposition 11)." if t.zero_cost else
                                            "not a zero-cost steady state (l(x_s, u_s) > 0).")]
    if study.against == "origin":
        notes.append("Without a terminal condition the loop drains the stored energy towards the origin (the cost "
                     "is bounded below by -H(x_k)), so target_error is measured against the origin.")
    gained = [(r.N, r.energy_change) for r in study.runs if r.energy_change > 0]
    if gained:
        notes.append("The loop ends with more stored energy than it started with (H(x_K) - H(x_0) > 0) at " +
                     ", ".join(f"N = {N} (+{dH:.4g})" for N, dH in gained) + ".")
    worst = max(r.energy_residual for r in study.runs)
    notes.append(f"Energy identity J_cl = H(x_K) - H(x_0) + sum_k d(x_k, u_k) along every run: largest relative "
                 f"residual {worst:.2e}.")
    settled = [(r.N, r.settled) for r in study.runs if r.settled > 0]
    if len(settled) >= 2:
        Ns, ds = np.log([s[0] for s in settled]), np.log([s[1] for s in settled])
        rate = float(np.polyfit(Ns, ds, 1)[0])
        notes.append(f"Settled distance against N: fitted rate N^{rate:.2f} over N = {[s[0] for s in settled]} "
                     "(least squares on log-log; informative, not part of the rule).")
    return notes


def predicting_result(mpc: MPCProblem) -> str:
    """The result that predicts the closed loop's behaviour when Theorem 9's hypotheses hold."""
    return ("Angeli, Amrit and Rawlings 2012 (terminal equality, strict dissipativity)" if
            mpc.terminal == "equality" else "Grüne 2013 (no terminal condition; Theorems 9 and 15)")


SPEC = PropertySpec(NAME, GROUP, {None: "closed-loop MPC"}, check,
                    after=("assumption_8", "strict_dissipativity", "turnpike"))

