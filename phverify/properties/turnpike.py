"""Energy-optimal transitions over growing horizons and the sum turnpike property
(paper, Definition 12 and Theorem 15):

    sum_{k<N} dist^2(x*_k, M) <= C = (C_1 - (H(x_N) - H(x_0))) / (h c^2)   for all N,

where C_1 is the cost of the control of eq. ``control_construction``: reach a
zero-cost steady state x_bar in M_opt from x0 in k_1 steps, rest there at zero cost,
and reach xN from x_bar in k_2 steps (which also proves C(M_opt, x_N) != {}).

Along every optimal solution the energy-balance sum (eq. energy-balance-sum) and the
dissipation inequality are checked. Growth criterion (a numerical trend, stated as
such): with S(N) the sums, the per-step increase r_i = (S(N_i) - S(N_{i-1})) /
(N_i - N_{i-1}) must decay; the sums are called unbounded when the last rate is
positive (beyond 1e-9 (1 + S)) and at least RATE_DECAY times the previous one
(S ~ a + b N gives r_i -> b > 0; a bounded S gives r_i -> 0). Verdict: ``passed``
when all solves converged, every sum with N >= k1 + k2 is <= C, and the rates decay;
``failed`` when they do not decay or a sum exceeds C; ``inconclusive`` when a solve
fails or fewer than three horizons were given. The rule detects linear growth; slower
(e.g. logarithmic) growth cannot be told from slow convergence on a few horizons, so
give horizons that span at least a factor of 16.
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
RATE_DECAY = 0.75         # r_last >= RATE_DECAY r_prev (and > 0): the sums grow without bound
COST_TOLERANCE = 1e-6     # relative, for monotonicity and cost >= Delta H
BALANCE_TOLERANCE = 1e-6  # relative, for the energy-balance sum along solutions


@dataclass
class HorizonResult:
    N: int
    best: OCPSolution
    attempts: list = field(default_factory=list)
    sum_dist2: float = float("nan")
    dist: np.ndarray | None = None     # dist(x*_k, M), k = 0..N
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
    result.dist = M.distance(sol.x)
    dist = result.dist[:-1]
    result.sum_dist2 = float(np.sum(dist**2))
    dH = batch(f.H, sol.x[1:]).ravel() - batch(f.H, X).ravel()
    alpha = float(ctx.model.step) * c**2 * dist**2
    result.inequality_violations = int(np.sum(dH - (cost - alpha) > 1e-7 * (1 + np.abs(cost) + np.abs(dH))))


def increase_rates(horizons, sums) -> list[float]:
    """r_i = (S(N_i) - S(N_{i-1})) / (N_i - N_{i-1}), the per-step increase of the sums."""
    return [(b - a) / (m - n) for n, m, a, b in zip(horizons, horizons[1:], sums, sums[1:])]


def sums_grow(horizons, sums) -> bool | None:
    """True when the per-step increase does not decay (unbounded), False when it does,
    None when fewer than three horizons make the trend undecidable."""
    rates = increase_rates(horizons, sums)
    if len(rates) < 2:
        return None
    last, previous = rates[-1], rates[-2]
    return bool(last > 1e-9 * (1 + abs(sums[-1])) and last >= RATE_DECAY * previous)


def theorem_15_bound(ctx: SchemeContext, c: float) -> dict | None:
    """C of Theorem 15 through the control construction with x_bar = 0 (a zero-cost steady state)."""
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
    for N in ctx.problem.horizons:
        check_reachable(ctx.model, ctx.problem, N)
    results = sweep(ctx, ctx.progress)
    failed = [r for r in results if not r.best.success]
    estimate, notes = _constant_on_visited_region(ctx, results)
    for r in results:
        along_solution(ctx, r, estimate.c)
    horizons = [r.N for r in results]
    sums = [r.sum_dist2 for r in results]
    is_ddr = ctx.model.scheme == "ddr"
    bound = theorem_15_bound(ctx, estimate.c) if is_ddr and not failed else None
    warnings = _warnings(ctx, results)
    grows = sums_grow(horizons, sums)
    details = {
        "horizons": horizons, "sum_dist2": sums, "costs": [r.best.cost for r in results],
        "bound": bound["C"] if bound else None, "construction": bound,
        "increase_rates": increase_rates(horizons, sums), "rate_decay": RATE_DECAY, "c": estimate.c,
        "c_exact": estimate.exact,
        "solves": [dict(r.best.summary(), attempts=[a.summary() for a in r.attempts]) for r in results],
        "energy_balance_residuals": [r.balance_residual for r in results],
        "inequality_violations": [r.inequality_violations for r in results], "warnings": warnings,
    }
    finding = Finding(NAME, Status.PASSED, "", details, notes=[_table(results)] + notes + warnings)
    finding.artifacts = {"results": results, "manifold": manifold_of(ctx),
                         "solve_seconds": [[a.seconds for a in r.attempts] for r in results]}
    finding.status, finding.evidence = _verdict(results, failed, sums, grows, bound, estimate, is_ddr)
    return finding


def _table(results) -> str:
    """Markdown table of the sweep: which start won, the solver's verdict, the sums."""
    rows = ["| N | optimal cost | sum dist^2 | winning start | IPOPT status | iterations | max constraint violation | "
            "energy-balance residual |", "|---|---|---|---|---|---|---|---|"]
    for r in results:
        b = r.best
        rows.append(f"| {r.N} | {b.cost:.8g} | {r.sum_dist2:.6g} | {b.start} (of {len(r.attempts)}) | {b.status} | "
                    f"{b.iterations} | {b.constraint_violation:.2g} | {r.balance_residual:.2g} |")
    return "\n".join(rows)


def _constant_on_visited_region(ctx: SchemeContext, results):
    """c for the trajectories: on R^n for linear F, else on V or on the box they visited."""
    visited = np.vstack([r.best.x for r in results if r.best.success] or [np.zeros((1, ctx.model.n))])
    if ctx.region.contains(visited).all() or ctx.model.linear is not None:
        note = [] if ctx.region.contains(visited).all() else [
            f"The optimal trajectories leave V = {ctx.region.describe()}; c holds on all of R^n (linear F)."]
        return manifold_constant(ctx), note
    region = Box.around(list(visited) + [ctx.region.lower, ctx.region.upper], ctx.model.n, margin=0.1, scale=1.0)
    return manifold_constant(ctx, region), [
        f"The optimal trajectories leave V = {ctx.region.describe()}; c was re-estimated on the visited box "
        f"{region.describe()}."]


def _verdict(results, failed, sums, grows, bound, estimate, is_ddr) -> tuple[Status, str]:
    table = ", ".join(f"N={r.N}: {s:.4g}" for r, s in zip(results, sums))
    if failed:
        return Status.INCONCLUSIVE, (f"IPOPT did not converge for N = {[r.N for r in failed]} "
                                     f"({failed[0].best.status}); raise --timeout or change the horizons")
    horizons = [r.N for r in results]
    above = bound is not None and any(s > bound["C"] * (1 + 1e-9) for N, s in zip(horizons, sums)
                                      if N >= bound["k1"] + bound["k2"])   # C covers N >= k1 + k2 only
    if above:
        return Status.FAILED, f"a sum exceeds the bound C = {bound['C']:.4g} of Theorem 15: {table}"
    if grows:
        rates = increase_rates(horizons, sums)
        return Status.FAILED, (f"numerical trend: the per-step increase of sum_k dist^2(x*_k, M) does not decay "
                               f"(last rates {rates[-2]:.3g}, {rates[-1]:.3g}), so the sums grow with N: {table}")
    if grows is None:
        return Status.INCONCLUSIVE, f"at least three horizons are needed to judge whether the sums stay bounded: {table}"
    if bound is None and is_ddr:
        return Status.INCONCLUSIVE, f"sums stay bounded ({table}) but the bound C of Theorem 15 could not be constructed"
    caveat = "" if estimate.exact else " (c is a sampled estimate, so C is numerical evidence)"
    bound_text = (f"every sum with N >= k1 + k2 is <= C = {bound['C']:.4g} (Theorem 15, k1 = k2 = {bound['k1']}, "
                  f"C1 = {bound['C1']:.4g}, c = {estimate.c:.4g}{caveat}); ") if bound else ""
    return Status.PASSED, (f"{bound_text}the per-step increase of the sums decays: {table}; all {len(results)} "
                           "horizons solved by IPOPT")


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
