"""Energy-optimal transitions over growing horizons and the sum turnpike property
(paper, Definition 3 and Theorem 3):

    sum_{k<N} dist^2(x*_k, M) <= C = (C_1 - (H(x_N) - H(x_0))) / (h c^2)   for all N,

where C_1 is the cost of the control of eq. ``control_construction``: reach a
zero-cost steady state x_bar in M_opt from x0 in k_1 steps, rest there at zero cost,
and reach xN from x_bar in k_2 steps (which also proves C(M_opt, x_N) != {}).

Along every optimal solution the energy-balance sum (eq. energy-balance-sum) and the
dissipation inequality are checked. Verdict: ``passed`` when all solves converged,
every sum is <= C, and the sums stay bounded (fitted growth exponent p < 0.5 of
sum ~ N^p over the three largest horizons); ``failed`` when they grow (p >= 0.5) or
exceed C; ``inconclusive`` when a solve fails.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..findings import Finding, Status
from ..numeric import batch
from ..ocp import OCPSolution, TransitionOCP, check_reachable, extend_through_turnpike, manifold_bridge
from ..region import Box
from .assumption_1 import manifold_constant
from .base import SchemeContext, manifold_of

NAME = "turnpike"
GROUP = "turnpike"
GROWTH_LIMIT = 0.5        # fitted exponent p of sum ~ N^p above which the sums are called unbounded
COST_TOLERANCE = 1e-6     # relative, for monotonicity and cost >= Delta H
BALANCE_TOLERANCE = 1e-6  # relative, for the energy-balance sum along solutions


@dataclass
class HorizonResult:
    N: int
    best: OCPSolution
    attempts: list = field(default_factory=list)
    sum_dist2: float = float("nan")
    balance_residual: float = float("nan")
    inequality_violations: int = 0


def best_of(ocp: TransitionOCP, guesses: list) -> tuple[OCPSolution, list]:
    attempts = [ocp.solve(g, name) for name, g in guesses]
    good = [s for s in attempts if s.success]
    best = min(good, key=lambda s: s.cost) if good else min(attempts, key=lambda s: s.constraint_violation)
    return best, attempts


def sweep(ctx: SchemeContext, progress=None) -> list[HorizonResult]:
    compiled, M = ctx.compiled, manifold_of(ctx)
    results, previous = [], None
    for N in ctx.problem.horizons:
        if progress:
            progress(f"{ctx.model.scheme}: turnpike N = {N}")
        ocp = TransitionOCP(compiled, ctx.problem, N, ctx.timeout)
        guesses = [("cold", None), ("manifold-bridge", manifold_bridge(ocp, M.project))]
        if previous is not None and previous.success:
            guesses.append(("turnpike-continuation", extend_through_turnpike(compiled, previous, N, M.distance)))
        best, attempts = best_of(ocp, guesses)
        results.append(HorizonResult(N, best, attempts))
        previous = best
    return results


def along_solution(ctx: SchemeContext, result: HorizonResult, c: float) -> None:
    """Energy-balance sum and dissipation inequality along one optimal solution."""
    f, M, sol = ctx.compiled, manifold_of(ctx), result.best
    X, U = sol.x[:-1], sol.u
    cost = batch(f.stage_cost, X, U).ravel()
    diss = batch(f.dissipation, X, U).ravel()
    H0, HN = float(f.H(sol.x[0])), float(f.H(sol.x[-1]))
    result.balance_residual = abs(cost.sum() - (HN - H0) - diss.sum()) / (1 + abs(cost).sum() + diss.sum())
    dist = M.distance(X)
    result.sum_dist2 = float(np.sum(dist**2))
    dH = batch(f.H, sol.x[1:]).ravel() - batch(f.H, X).ravel()
    alpha = float(ctx.model.step) * c**2 * dist**2
    result.inequality_violations = int(np.sum(dH - (cost - alpha) > 1e-7 * (1 + np.abs(cost) + np.abs(dH))))


def growth_exponent(horizons, sums) -> float | None:
    N, S = np.asarray(horizons[-3:], float), np.asarray(sums[-3:], float)
    if len(N) < 2 or np.any(S <= 1e-12):
        return None if len(N) < 2 else 0.0
    return float(np.polyfit(np.log(N), np.log(S), 1)[0])


def theorem_3_bound(ctx: SchemeContext, c: float) -> dict | None:
    """C of Theorem 3 through the control construction with x_bar = 0 (a zero-cost steady state)."""
    if c <= 0:
        return None
    compiled, problem = ctx.compiled, ctx.problem
    n, m = ctx.model.n, ctx.model.m
    x_bar = np.zeros(n)
    if np.linalg.norm(np.array(compiled.step(x_bar, np.zeros(m))).ravel()) > 1e-12:
        return None
    M = manifold_of(ctx)
    shortest = -(-n // m)   # a k-step leg has m k free inputs for n terminal conditions
    for k in sorted({shortest, n, 2 * n, 4 * n, 8 * n, 16 * n}):
        legs = []
        for start, end in ((problem.x0, x_bar), (x_bar, problem.xN)):
            ocp = TransitionOCP(compiled, problem, k, ctx.timeout, x0=start, xN=end)
            best, _ = best_of(ocp, [("cold", None), ("manifold-bridge", manifold_bridge(ocp, M.project))])
            legs.append(best)
        if all(leg.success for leg in legs):
            C1 = legs[0].cost + legs[1].cost
            dH = float(compiled.H(problem.xN)) - float(compiled.H(problem.x0))
            C = (C1 - dH) / (float(ctx.model.step) * c**2)
            return {"k1": k, "k2": k, "x_bar": x_bar.tolist(), "u_bar": [0.0] * m, "C1": C1, "C": C, "c": c,
                    "reachability": "C(M_opt, x_N) is non-empty: x0 reaches x_bar and x_bar reaches x_N"}
    return None


def check(ctx: SchemeContext) -> Finding:
    if ctx.problem is None:
        return Finding(NAME, Status.SKIPPED, "the case declares no TransitionProblem")
    check_reachable(ctx.model, ctx.problem, max(ctx.problem.horizons))
    results = sweep(ctx, ctx.progress)
    failed = [r for r in results if not r.best.success]
    visited = np.vstack([r.best.x for r in results if r.best.success] or [np.zeros((1, ctx.model.n))])
    region = ctx.region
    notes = []
    if not ctx.region.contains(visited).all():
        region = Box.around(list(visited) + [ctx.region.lower, ctx.region.upper], ctx.model.n, margin=0.1, scale=1.0)
        notes.append(f"The optimal trajectories leave V = {ctx.region.describe()}; c was re-estimated on the "
                     f"visited box {region.describe()}.")
    estimate = manifold_constant(ctx, region if region is not ctx.region else None)
    for r in results:
        along_solution(ctx, r, estimate.c)
    horizons = [r.N for r in results]
    sums = [r.sum_dist2 for r in results]
    costs = [r.best.cost for r in results]
    p = growth_exponent(horizons, sums)
    is_ddr = ctx.model.scheme == "ddr"
    bound = theorem_3_bound(ctx, estimate.c) if is_ddr and not failed else None
    warnings = _warnings(ctx, results)
    details = {
        "horizons": horizons, "sum_dist2": sums, "costs": costs, "bound": bound["C"] if bound else None,
        "construction": bound, "growth_exponent": p, "growth_limit": GROWTH_LIMIT, "c": estimate.c,
        "solves": [dict(r.best.summary(), attempts=[a.summary() for a in r.attempts]) for r in results],
        "energy_balance_residuals": [r.balance_residual for r in results],
        "inequality_violations": [r.inequality_violations for r in results], "warnings": warnings,
    }
    finding = Finding(NAME, Status.PASSED, "", details, notes=notes + warnings)
    finding.artifacts = {"results": results, "manifold": manifold_of(ctx),
                         "solve_seconds": [[a.seconds for a in r.attempts] for r in results]}
    table = ", ".join(f"N={N}: {s:.4g}" for N, s in zip(horizons, sums))
    if failed:
        finding.status = Status.INCONCLUSIVE
        finding.evidence = f"IPOPT did not converge for N = {[r.N for r in failed]} ({failed[0].best.status})"
        return finding
    grows = p is not None and p >= GROWTH_LIMIT
    # Theorem 3's C bounds horizons N >= k1 + k2 (the construction needs that many steps)
    above = bound is not None and any(s > bound["C"] for N, s in zip(horizons, sums)
                                      if N >= bound["k1"] + bound["k2"])
    if grows or above:
        finding.status = Status.FAILED
        finding.evidence = (f"sum_k dist^2(x*_k, M) grows with N (fitted exponent p = {p:.2f} >= {GROWTH_LIMIT})"
                            if grows else f"a sum exceeds the bound C = {bound['C']:.4g}") + f": {table}"
        return finding
    if bound is None and is_ddr:
        finding.status = Status.INCONCLUSIVE
        finding.evidence = f"sums stay bounded ({table}) but the bound C of Theorem 3 could not be constructed"
        return finding
    bound_text = f"every sum with N >= k1 + k2 is <= C = {bound['C']:.4g} (Theorem 3, k1 = k2 = {bound['k1']}, " \
                 f"C1 = {bound['C1']:.4g}, " \
                 f"c = {estimate.c:.4g}); " if bound else ""
    finding.evidence = (f"{bound_text}sums bounded (fitted exponent p = {p:.2f} < {GROWTH_LIMIT}): {table}; "
                        f"all {len(results)} horizons solved by IPOPT")
    return finding


def _warnings(ctx: SchemeContext, results) -> list[str]:
    out = []
    dH = float(ctx.compiled.H(ctx.problem.xN)) - float(ctx.compiled.H(ctx.problem.x0))
    for a, b in zip(results, results[1:]):
        if b.best.cost > a.best.cost + COST_TOLERANCE * (1 + abs(a.best.cost)):
            out.append(f"Warning: the optimal cost rises from N = {a.N} ({a.best.cost:.8g}) to N = {b.N} "
                       f"({b.best.cost:.8g}) although a longer horizon can rest at a zero-cost steady state: "
                       "a local minimum was found.")
    for r in results:
        if r.best.cost - dH < -COST_TOLERANCE * (1 + abs(dH)):
            out.append(f"Warning: at N = {r.N} the cost {r.best.cost:.8g} is below H(xN) - H(x0) = {dH:.8g}, "
                       "which the energy balance forbids.")
        if r.balance_residual > BALANCE_TOLERANCE:
            out.append(f"Warning: the energy-balance sum misses by {r.balance_residual:.3g} (relative) at N = {r.N}.")
        if r.inequality_violations:
            out.append(f"Warning: the dissipation inequality fails at {r.inequality_violations} steps for N = {r.N}.")
    return out
