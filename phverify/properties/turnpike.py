"""Energy-optimal transitions over growing horizons and the sum turnpike property
(paper, Definition 12 and Theorem 15 (sum turnpike)):

    sum_{k<N} dist^2(x*_k, M) <= C = (C_1 - (H(x_N) - H(x_0))) / (h c^2)   for all N,

where C_1 is the cost of the control of eq. ``control_construction``: reach the
zero-cost steady state x_bar = 0 of M_opt from x0 in k_1 steps, rest there, and reach
xN in k_2 steps (which also proves C(M_opt, x_N) != {}).

Each horizon is solved from a portfolio of starts (:mod:`phverify.ocp.starts`; one start
for a linear model, whose QP is convex); the best is reported with the energy lower
bound and its gap. The rule that decides (written into the finding as ``rule``):

* ``theorem-15-bound`` — the dissipation does not depend on u (Theorem 9), Assumption 8
  holds and C is finite: ``failed`` when a sum with N >= k1 + k2 exceeds C (beyond an
  absolute tolerance scaled to the problem), with that N as the counterexample;
  ``passed`` when every such sum is <= C and the trend is not growth.
* ``growth-fit`` — no bound applies (the midpoint rule, or C unavailable): over the
  horizons N >= N_max / 8 the sums grow when the per-step rate dS/dN holds steady or the
  last step of the sweep adds at least 30 % of S(N_max), stay bounded when it adds at most
  10 % (or less than the tolerance) (:func:`growth_trend`), and the verdict is
  ``inconclusive`` in between or unless the horizons span at least 16x.
  Growth is ``failed`` only for a linear model (global optima); along best-of-K nonlinear
  optima it is ``inconclusive``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from phverify.core.findings import Finding, Status
from phverify.core.region import Box
from phverify.numeric.compile import batch
from phverify.numeric.geometry import Manifold
from phverify.ocp import starts
from phverify.ocp.linear_qp import INACCURATE, beyond_budget, settled, structured_attempt
from phverify.ocp.reachability import certified_unreachable
from phverify.ocp.solution import OCPSolution, solver_advice
from phverify.ocp.transcription import (
    MultiStart,
    SumRange,
    TransitionOCP,
    UnreachableError,
    advice,
    best_of,
    check_reachable,
    cross_checked,
    energy_lower_bound,
    solver_label,
    sum_dist2_extremes,
)
from phverify.properties.assumption_8 import ManifoldConstant, manifold_constant
from phverify.properties.spec import PropertySpec, SchemeContext, manifold_of, theorem_9_hypotheses

NAME = "turnpike"
GROUP = "turnpike"
BALANCE_TOLERANCE = 1e-6      # relative, for the energy-balance sum along solutions
COST_TOLERANCE = 1e-7         # relative cost accuracy of IPOPT's optima (tol 1e-10), for the sum tolerance
MIN_SPAN = 16                 # N_max / N_min needed for a verdict from the growth fit
EXTEND_UP_TO = 1280           # the largest horizon the growth fit may add by doubling
ROUNDOFF = 1e-12              # residuals below this print as "< 1e-12" in the report
FIT_WINDOW = 8                # the fit uses the horizons N >= N_max / FIT_WINDOW
GROWING_SHARE, BOUNDED_SHARE = 0.3, 0.1   # of S(N_max), added by the last step of the sweep
RATE_HOLD = 0.75              # r_last >= RATE_HOLD r_prev > 0: the per-step rate holds steady (linear growth)


@dataclass
class HorizonResult:
    N: int
    solve: MultiStart
    sum_dist2: float = float("nan")
    sum_dist2_range: SumRange | None = None  # over the (eps-)optimal set, linear models
    dist: np.ndarray | None = None           # dist(x*_k, M), k = 0..N
    balance_residual: float = float("nan")
    inequality_violations: int = 0

    @property
    def best(self):
        return self.solve.best


@dataclass(frozen=True)
class TurnpikeBound:
    """C of Theorem 15 (sum turnpike) from the control construction."""

    k1: int
    k2: int
    x_bar: np.ndarray
    u_bar: np.ndarray
    C1: float
    dH: float
    step: float
    legs: tuple

    def C(self, c: float) -> float:
        return (self.C1 - self.dH) / (self.step * c**2)

    def to_json(self, c: float) -> dict:
        return {"k1": self.k1, "k2": self.k2, "x_bar": self.x_bar.tolist(), "u_bar": self.u_bar.tolist(),
                "C1": self.C1, "C": self.C(c), "c": c,
                "reachability": "C(M_opt, x_N) is non-empty: x0 reaches x_bar and x_bar reaches x_N"}


@dataclass(frozen=True)
class Trend:
    """How the sums behave over the largest horizons (:func:`growth_trend`)."""

    kind: str          # "bounded", "growing", "undecided", "too-few"
    slope: float
    share: float       # (S(N_max) - S(N_prev)) / S(N_max): what the last step of the sweep adds
    used: tuple

    def describe(self) -> str:
        if self.kind == "too-few":
            return "fewer than three horizons to fit"
        return (f"over N = {list(self.used)}: the last step adds {self.share:.3g} of S(N_max) ({self.kind}; "
                f"least-squares slope over these N: {self.slope:.3g})")


def growth_trend(horizons, sums, tolerance: float) -> Trend:
    """Classify the sums by the largest horizons (those N >= N_max / FIT_WINDOW):

    * growing — the last two per-step rates r = dS/dN are positive and the later one is at
      least RATE_HOLD times the earlier (S ~ a + bN: r -> b; a convergent S: r decays by 2x
      or more per doubling of N), or the last step of the sweep adds at least GROWING_SHARE
      of S(N_max);
    * bounded — the last step adds less than the tolerance, or at most BOUNDED_SHARE of S(N_max);
    * undecided — in between (e.g. logarithmic growth, whose rate halves per doubling).

    The slope b of a least-squares fit S = a + bN over these horizons is reported beside it."""
    N_max = max(horizons)
    used = [(N, S) for N, S in zip(horizons, sums) if N >= N_max / FIT_WINDOW]
    if len(used) < 3:
        return Trend("too-few", float("nan"), float("nan"), tuple(N for N, _ in used))
    Ns, Ss = np.array(used, dtype=float).T
    slope = float(np.polyfit(Ns, Ss, 1)[0])
    last_rise = Ss[-1] - Ss[-2]
    share = last_rise / max(abs(Ss[-1]), tolerance)
    rates = np.diff(Ss) / np.diff(Ns)
    steady = rates[-2] > 0 and rates[-1] >= RATE_HOLD * rates[-2] and rates[-1] * N_max > tolerance
    if last_rise <= tolerance:
        kind = "bounded"
    elif steady or share >= GROWING_SHARE:
        kind = "growing"
    elif share <= BOUNDED_SHARE:
        kind = "bounded"
    else:
        kind = "undecided"
    return Trend(kind, slope, float(share), tuple(int(N) for N in Ns))


def _sum_tolerance(ctx: SchemeContext, c: float, dH: float, costs) -> float:
    """An absolute tolerance for the sums: a cost error delta moves the sums by at most
    delta / (h c^2) (Theorem 9's slack), plus round-off of the distances."""
    scale = 1 + abs(dH) + max(abs(v) for v in costs)
    h = float(ctx.model.step)
    return COST_TOLERANCE * scale / (h * c**2) if c > 0 else COST_TOLERANCE * scale


def horizon_starts(ctx, ocp, previous, bound, rng, rest_rng, near_rng, rest, extra_rng=None) -> list:
    """The start portfolio of one horizon (one start for a linear model's convex QP);
    ``rest`` is x0's nearest point of M, ``previous`` the previous horizon's result;
    ``extra_rng`` (given on the sweep's shortest horizon: a stream of its own, so the other random
    starts stay what they were) draws starts.EXTRA_RANDOM_STARTS more random starts in V
    (random-7, ...); ``near_rng`` draws starts.NEAR_RANDOM_STARTS random starts in the box of the ends
    (random-near-1, ...: :func:`starts.endpoint_box`). Beyond starts.RANDOM_STARTS_UP_TO the random
    start is ``random-rest-1``, a rest at a random point of M drawn from ``rest_rng``
    (:func:`starts.random_rest_point`)."""
    compiled, N, m = ctx.compiled, ocp.N, ctx.model.m
    line = ("straight-line", starts.straight_line(N, ocp.x0, ocp.xN, m))
    if ctx.model.linear is not None:
        return [line]
    guesses = [line, ("zero", starts.zero(N, ocp.x0, ocp.xN, m)),
               ("rest-on-M", starts.rest_on_manifold(compiled, N, ocp.x0, ocp.xN, rest)),
               ("manifold-bridge", starts.manifold_bridge(N, ocp.x0, ocp.xN, m, rest))]
    if previous is not None and previous.best.success:
        guesses.append(("continuation", starts.continuation(compiled, previous.best.x, previous.best.u, N,
                                                            previous.dist)))
    if bound is not None:
        built = starts.construction(bound.legs, N, bound.x_bar, bound.u_bar)
        if built is not None:
            guesses.append(("construction", built))
    bounds = ctx.problem.input_bounds(m)
    u_bound = np.where(np.isfinite(bounds), bounds, 1.0)
    count = starts.RANDOM_STARTS if N <= starts.RANDOM_STARTS_UP_TO else 0
    for i in range(count):
        guesses.append((f"random-{i + 1}", starts.random_start(N, ocp.x0, ocp.xN, m, ctx.region.lower,
                                                                ctx.region.upper, u_bound, rng)))
    if count:
        lower, upper = starts.endpoint_box(ocp.x0, ocp.xN)
        for i in range(starts.NEAR_RANDOM_STARTS):
            guesses.append((f"random-near-{i + 1}", starts.random_start(N, ocp.x0, ocp.xN, m, lower, upper, u_bound,
                                                                         near_rng)))
    else:
        point = starts.random_rest_point(ctx.region.lower, ctx.region.upper, manifold_of(ctx).project, rest_rng)
        guesses.append(("random-rest-1", starts.rest_on_manifold(compiled, N, ocp.x0, ocp.xN, point)))
    if extra_rng is not None:
        for i in range(count, count + starts.EXTRA_RANDOM_STARTS):
            guesses.append((f"random-{i + 1}", starts.random_start(N, ocp.x0, ocp.xN, m, ctx.region.lower,
                                                                    ctx.region.upper, u_bound, extra_rng)))
    return guesses


def sweep(ctx: SchemeContext, bound: TurnpikeBound | None, progress=None) -> list[HorizonResult]:
    """Every horizon solved from its start portfolio, in the given order (each continuing from the
    previous one; the shortest, whose solves are the cheapest, with starts.EXTRA_RANDOM_STARTS
    more random starts, which continuation carries upwards), then, for a nonlinear model, the
    downward pass (:func:`descend`)."""
    compiled, problem, M = ctx.compiled, ctx.problem, manifold_of(ctx)
    assert problem is not None, "check() returns early when the case declares no TransitionProblem"
    rng, extra_rng = ctx.rng(NAME, "random starts"), ctx.rng(NAME, "extra random starts")
    rest_rng, near_rng = ctx.rng(NAME, "random rest points"), ctx.rng(NAME, "random starts near the ends")
    lower = energy_lower_bound(compiled, problem.x0, problem.xN)
    rest = starts.rest_point(problem.x0, M.project) if ctx.model.linear is None else None
    results, previous, shortest = [], None, min(problem.horizons)
    for N in problem.horizons:
        if progress:
            progress(f"{ctx.model.scheme}: turnpike N = {N}")
        if _lp_unreachable(ctx, N):         # no solve: _unreachable gives the reason and drops the horizon
            results.append(HorizonResult(N, _not_solved(ctx, N)))
            continue
        ocp = TransitionOCP(compiled, problem, N, ctx.timeout, engine=ctx.engine)
        extra = extra_rng if N == shortest else None
        solve = best_of(ocp, horizon_starts(ctx, ocp, previous, bound, rng, rest_rng, near_rng, rest, extra), lower,
                        ctx.cross_check)
        result = HorizonResult(N, solve, dist=M.distance(solve.best.x))   # once: continuation and sums share it
        results.append(result)
        previous = result
    if ctx.model.linear is None:
        descend(ctx, results, progress)
    return results


FROM_LONGER = "from-longer"   # the downward pass's start: the next longer horizon's best, cut short


def descend(ctx: SchemeContext, results: list[HorizonResult], progress=None) -> None:
    """The downward pass: from the second longest horizon down, each horizon is solved once more
    from the best optimum of the next longer solved horizon cut short (:func:`starts.compressed`),
    an attempt named FROM_LONGER, and keeps the better optimum (so an improvement carries down)."""
    assert ctx.problem is not None, "check() returns early when the case declares no TransitionProblem"
    M, solved = manifold_of(ctx), sorted((r for r in results if r.best.start != "none"), key=lambda r: r.N)
    for shorter, longer in reversed(list(zip(solved, solved[1:]))):
        if not longer.best.success or longer.N <= shorter.N:
            continue
        if progress:
            progress(f"{ctx.model.scheme}: turnpike N = {shorter.N} from N = {longer.N}")
        ocp = TransitionOCP(ctx.compiled, ctx.problem, shorter.N, ctx.timeout, engine=ctx.engine)
        guess = starts.compressed(longer.best.x, longer.best.u, shorter.N)
        before = shorter.best
        shorter.solve = with_attempt(ocp, shorter.solve, ocp.solve(guess, FROM_LONGER), ctx.cross_check)
        if shorter.best is not before:
            shorter.dist = M.distance(shorter.best.x)


def with_attempt(ocp: TransitionOCP, solve: MultiStart, attempt: OCPSolution, cross_check: bool) -> MultiStart:
    """``solve`` with one more attempt, whose cost replaces the best when it is lower (a success
    always replaces a best that did not succeed); a new best is cross-checked when asked."""
    better = attempt.success and (not solve.best.success or attempt.cost < solve.best.cost)
    if not better:
        return dataclasses.replace(solve, attempts=[*solve.attempts, attempt])
    result = MultiStart(attempt, [*solve.attempts, attempt], solve.lower_bound, solve.convex)
    return cross_checked(ocp, result) if cross_check else result


LP_FIRST_FROM = 20    # states: from this size the feasibility LP decides before any solve


def _lp_unreachable(ctx: SchemeContext, N: int) -> bool:
    """A linear model whose x_N is unreachable in N steps before any solve: by the exact rank
    certificate modulo a prime (any size: milliseconds), or, with at least LP_FIRST_FROM states,
    by the feasibility LP when the structured QP does not end near-feasible (on such a model an
    infeasible QP would cost IPOPT minutes before it says so; the QP's solve is kept for the
    sweep, and the LP, tens of seconds at n = 40-100, runs only where it has something to decide;
    beyond EXACT_DENSE_MAX states it is the sparse LP in the step coordinates, StepQP.infeasible).
    Smaller models solve first and ask the LP only when no start succeeded (_unreachable), so the
    LP never overrides a solve there (the certificate is exact about the stored x_N, and withdrawn
    where a rounded x_N lies within rounding of the reachable set). No NLP solver is built for such
    a horizon."""
    L = ctx.model.linear
    if L is None:
        return False
    assert ctx.problem is not None
    if certified_unreachable(ctx.model, ctx.problem.x0, ctx.problem.xN, N) is not None:
        return True
    if ctx.model.n < LP_FIRST_FROM or _structured_qp_reaches(ctx, N):
        return False
    try:
        check_reachable(ctx.model, ctx.problem, N)     # the LP; its verdict is kept for _unreachable
    except UnreachableError:
        return True
    return False


def _structured_qp_reaches(ctx: SchemeContext, N: int) -> bool:
    """Whether the structured QP ends at a transfer that meets the dynamics and the bounds (solved,
    or near-feasible but flagged inaccurate): then x_N is reachable and no LP is needed. The structured
    QP takes one bound for all inputs and one for all states (as in TransitionOCP), else: False."""
    assert ctx.problem is not None
    sol = structured_attempt(ctx.model, ctx.problem, N, timeout=ctx.timeout)
    return sol is not None and settled(sol)


def _not_solved(ctx: SchemeContext, N: int) -> MultiStart:
    """The placeholder of a horizon shown unreachable before any solve (never reported as a solve)."""
    assert ctx.problem is not None
    n, m = ctx.model.n, ctx.model.m
    x = np.vstack([np.linspace(ctx.problem.x0, ctx.problem.xN, N + 1)]).reshape(N + 1, n)
    sol = OCPSolution(x, np.zeros((N, m)), float("nan"), "unreachable (not solved)", False, 0, float("inf"),
                      0.0, "none")
    return MultiStart(sol, [sol], float("nan"), True)


def along_solution(ctx: SchemeContext, result: HorizonResult, c: float) -> None:
    """Energy-balance sum and dissipation inequality along one optimal solution."""
    f, M, sol = ctx.compiled, manifold_of(ctx), result.best
    X, U = sol.x[:-1], sol.u
    cost = batch(f.stage_cost, X, U).ravel()
    diss = batch(f.dissipation, X, U).ravel()
    H0, HN = float(f.H(sol.x[0])), float(f.H(sol.x[-1]))
    result.balance_residual = abs(cost.sum() - (HN - H0) - diss.sum()) / (1 + abs(cost).sum() + diss.sum())
    if result.dist is None:
        result.dist = M.distance(sol.x)
    dist = result.dist[:-1]
    result.sum_dist2 = math.fsum(dist**2)   # exactly rounded: independent of summation order and alignment
    dH = batch(f.H, sol.x[1:]).ravel() - batch(f.H, X).ravel()
    alpha = float(ctx.model.step) * c**2 * dist**2
    result.inequality_violations = int(np.sum(dH - (cost - alpha) > 1e-7 * (1 + np.abs(cost) + np.abs(dH))))


def theorem_15_bound(ctx: SchemeContext) -> TurnpikeBound | None:
    """The control construction with x_bar = 0 (a zero-cost steady state in M_opt): the
    shortest legs x0 -> 0 and 0 -> xN that IPOPT solves, each the best of its starts (a leg
    length at which the rank certificate shows a leg unreachable is not solved)."""
    compiled, problem, model = ctx.compiled, ctx.problem, ctx.model
    assert problem is not None, "check() returns early when the case declares no TransitionProblem"
    n, m = model.n, model.m
    x_bar, u_bar = np.zeros(n), np.zeros(m)
    if np.linalg.norm(np.array(compiled.step(x_bar, u_bar)).ravel()) > 1e-12:
        return None
    M = manifold_of(ctx)
    shortest = -(-n // m)   # a k-step leg has m k free inputs for n terminal conditions
    dH = float(compiled.H(problem.xN)) - float(compiled.H(problem.x0))
    for k in sorted({shortest, n, 2 * n, 4 * n, 8 * n, 16 * n}):
        if beyond_budget(model, k):
            break                               # longer legs are larger still
        if _leg_unreachable(ctx, problem.x0, x_bar, k) or _leg_unreachable(ctx, x_bar, problem.xN, k):
            continue
        legs = []
        for start, end in ((problem.x0, x_bar), (x_bar, problem.xN)):
            ocp = TransitionOCP(compiled, problem, k, ctx.timeout, x0=start, xN=end, engine=ctx.engine)
            guesses = [("straight-line", ocp.cold_start()),
                       ("manifold-bridge", starts.manifold_bridge(k, ocp.x0, ocp.xN, m,
                                                                  starts.rest_point(start, M.project)))]
            legs.append(best_of(ocp, guesses, energy_lower_bound(compiled, start, end)).best)
        if all(leg.success for leg in legs):
            return TurnpikeBound(k, k, x_bar, u_bar, legs[0].cost + legs[1].cost, dH, float(model.step), tuple(legs))
    return None


def _leg_unreachable(ctx: SchemeContext, start, end, k: int) -> bool:
    """Whether the rank certificate proves ``end`` unreachable from ``start`` in k steps (linear models)."""
    return certified_unreachable(ctx.model, start, end, k) is not None


def unpredicted(ctx: SchemeContext) -> str | None:
    """Why no result of the paper predicts a turnpike here (the finding is then an observation),
    or None: the dissipation depends on u (the midpoint rule: Proposition 4's footnote says strict
    dissipativity would imply one, but it is not given), H is not quadratic, or Assumption 8's
    hypotheses fail."""
    hypotheses, why = theorem_9_hypotheses(ctx)
    return why if hypotheses == "fail" else None


def planned_horizons(ctx: SchemeContext, needs_fit: bool) -> tuple[tuple[int, ...], list[int]]:
    """The horizons to solve and the ones added: when the growth fit decides (no bound applies)
    and the given horizons cannot decide it — fewer than three, a span under MIN_SPAN, or fewer
    than three in the fit's window N >= N_max / FIT_WINDOW — doublings of the largest are added
    up to EXTEND_UP_TO and within the structured QP's memory budget (not with ``--exact-horizons``)."""
    assert ctx.problem is not None
    given = tuple(ctx.problem.horizons)
    if not needs_fit or not ctx.extend_horizons:
        return given, []
    horizons = sorted(given)
    added: list[int] = []
    while not _can_decide(horizons) and 2 * horizons[-1] <= EXTEND_UP_TO \
            and not beyond_budget(ctx.model, 2 * horizons[-1]):
        horizons.append(2 * horizons[-1])
        added.append(horizons[-1])
    return tuple(horizons), added


def _can_decide(horizons) -> bool:
    """Whether the growth fit can reach a verdict from these horizons (ascending)."""
    in_window = sum(1 for N in horizons if N >= horizons[-1] / FIT_WINDOW)
    return len(horizons) >= 3 and horizons[-1] / horizons[0] >= MIN_SPAN and in_window >= 3


def theorem_applies(ctx: SchemeContext) -> str | None:
    """None when Theorem 15's hypotheses hold as far as checked, else the reason they do not
    (:func:`phverify.properties.spec.theorem_9_hypotheses`, which strict dissipativity reads too)."""
    return theorem_9_hypotheses(ctx)[1]


def optimum_is_unique(model) -> str | None:
    """Why sum dist^2 is the same at every optimum of a linear model's QP, or None.

    On the dynamics the cost is Delta H + sum_k z_k^T W z_k (W >= 0), convex, so two
    optima differ by a direction d with W-form zero at every step. DDR: W only sees
    F dx_k, so dx_k lies in M and dist(x_k, M) is unchanged. Midpoint: the step-k term
    is ||G Q J_-^{-1}(2 dx_k + h B du_k)||^2; when G Q J_-^{-1} B has full column rank,
    dx_0 = 0 forces du_0 = 0, then dx_1 = 0, and so on: the optimum is a single point."""
    if not model.dissipation_depends_on_input:
        return "the sum is constant on the optimal set (optima differ only by directions in M)"
    if model.linear.input_block_is_definite():
        return "the optimum is unique (G Q J_-^{-1} B has full column rank, exact)"
    return None


def second_stage(ctx: SchemeContext, result: HorizonResult) -> None:
    """Linear models: the range of sum dist^2 over the optimal set of the QP — a point
    when :func:`optimum_is_unique` says so, else computed over the eps-optimal set
    (min: convex; max: the best of IPOPT's local maxima, a lower bound of the max)."""
    if ctx.model.linear is None or not result.best.success:
        return
    if optimum_is_unique(ctx.model):
        result.sum_dist2_range = SumRange(result.sum_dist2, result.sum_dist2, 0, 0)   # a point: nothing searched
        return
    assert ctx.problem is not None, "check() returns early when the case declares no TransitionProblem"
    result.sum_dist2_range = sum_dist2_extremes(ctx.compiled, ctx.problem, result.best, manifold_of(ctx),
                                                ctx.timeout)


def check(ctx: SchemeContext) -> Finding:
    if ctx.problem is None:
        return Finding(NAME, Status.SKIPPED, "the case declares no TransitionProblem")
    too_large = beyond_budget(ctx.model, max(ctx.problem.horizons), ctx.problem)
    if too_large:
        return Finding(NAME, Status.INCONCLUSIVE, f"not solved: {too_large}; shorten the horizons "
                       "(--horizons) or reduce the model", {"not_solved": too_large})
    why_not = theorem_applies(ctx)
    bound = theorem_15_bound(ctx) if why_not is None else None
    horizons, added = planned_horizons(ctx, needs_fit=why_not is not None or bound is None)
    if added:
        extended = dataclasses.replace(ctx, problem=dataclasses.replace(ctx.problem, horizons=horizons))
        extended.__dict__.update({k: v for k, v in vars(ctx).items() if k in ("compiled", "manifold")})  # cached
        ctx = extended
    results = sweep(ctx, bound, ctx.progress)
    unreachable = _unreachable(ctx, results)     # dropped from the verdict, each with its reason
    results = [r for r in results if r.N not in unreachable]
    observation = unpredicted(ctx)
    if not results:
        return Finding(NAME, Status.INCONCLUSIVE, "no horizon can reach x_N: " + "; ".join(unreachable.values()),
                       {"unreachable": {str(N): why for N, why in unreachable.items()}}, observation=observation)
    estimate, notes = _constant_on_visited_region(ctx, results, bound)
    if added:
        notes.insert(0, f"The horizons were extended by doubling to N = {', '.join(map(str, added))}: the growth "
                        f"fit needs at least three horizons spanning >= {MIN_SPAN}x (--exact-horizons keeps the "
                        "given ones).")
    notes += [f"N = {N} was left out of the verdict: {why}." for N, why in unreachable.items()]
    for r in results:
        along_solution(ctx, r, estimate.c)
        second_stage(ctx, r)
    verdict = decide(ctx, results, bound, estimate, why_not)
    found = TurnpikeSweep(results, bound, estimate, verdict, manifold_of(ctx))
    details = found.to_json()
    if unreachable:
        details["unreachable"] = {str(N): why for N, why in unreachable.items()}
    status, evidence = verdict.status, verdict.evidence
    if ctx.manifold_is_everything() and status.holds:
        status, evidence = Status.VACUOUS, f"M = R^n, so every dist(x_k, M) = 0 and the sums vanish: {evidence}"
    if added:
        evidence = f"horizons extended to N = {', '.join(map(str, added))}; {evidence}"
    return Finding(NAME, status, evidence, details,
                   notes=[_table(results), f"Rule: {verdict.rule_text}"] + notes + _warnings(ctx, results),
                   payload=found, observation=observation,
                   result="Definition 12 (sum turnpike), observed: Theorem 15 does not apply" if observation else None,
                   expected_by="M = R^n (no dissipation)" if status is Status.VACUOUS else None)


def _unreachable(ctx: SchemeContext, results: list[HorizonResult]) -> dict[int, str]:
    """{N: why} for the horizons whose target an LP on the linear dynamics shows unreachable (a
    solved horizon is reachable; the LP decides only where no start succeeded and the structured
    QP did not end near-feasible but inaccurate)."""
    out: dict[int, str] = {}
    assert ctx.problem is not None
    for r in results:
        if not r.best.success and INACCURATE not in r.best.status:
            try:
                check_reachable(ctx.model, ctx.problem, r.N)
            except UnreachableError as err:
                out[r.N] = str(err)
    return out


@dataclass
class TurnpikeSweep:
    """The turnpike finding's typed payload: the best optimum of every horizon (ascending N),
    the bound C of Theorem 15 when it was constructed, the constant c it used, the verdict
    and the manifold M the distances are measured to."""

    results: list[HorizonResult]
    bound: TurnpikeBound | None
    estimate: ManifoldConstant
    verdict: Verdict
    manifold: Manifold

    @property
    def horizons(self) -> list[int]:
        return [r.N for r in self.results]

    @property
    def sum_dist2(self) -> list[float]:
        return [r.sum_dist2 for r in self.results]

    @property
    def costs(self) -> list[float]:
        return [r.best.cost for r in self.results]

    @property
    def C(self) -> float | None:
        """C of Theorem 15, or None when no bound applies."""
        return self.bound.C(self.estimate.c) if self.bound and self.estimate.c > 0 else None

    @property
    def failed_statuses(self) -> list[str]:
        """IPOPT's status of every horizon whose best start did not succeed."""
        return [str(r.best.status) for r in self.results if not r.best.success]

    @property
    def solve_seconds(self) -> list[list[float]]:
        return [[a.seconds for a in r.solve.attempts] for r in self.results]

    def to_json(self) -> dict:
        bound, estimate, verdict, results = self.bound, self.estimate, self.verdict, self.results
        return {
            "horizons": self.horizons, "sum_dist2": self.sum_dist2, "costs": self.costs, "bound": self.C,
            "construction": bound.to_json(estimate.c) if bound and estimate.c > 0 else None,
            "rule": verdict.rule, "rule_text": verdict.rule_text, "tolerance": verdict.tolerance,
            "trend": vars(verdict.trend) if verdict.trend else None, "counterexample": verdict.counterexample,
            "lower_bounds": [r.solve.lower_bound for r in results], "gaps": [r.solve.gap for r in results],
            "starts": [r.solve.starts_summary() for r in results],
            "sum_dist2_range": [[r.sum_dist2_range.low, r.sum_dist2_range.high] if r.sum_dist2_range else None
                                for r in results],
            "sum_dist2_maxima_converged": [[r.sum_dist2_range.maxima_converged, r.sum_dist2_range.maxima_tried]
                                           if r.sum_dist2_range and r.sum_dist2_range.maxima_tried else None
                                           for r in results],
            "c": estimate.c, "c_exact": estimate.exact,
            "c_certified": estimate.c if estimate.exact else estimate.certified,
            "c_region": estimate.region.to_json() if estimate.region else "R^n",
            "solves": [dict(r.best.summary(), attempts=[a.summary() for a in r.solve.attempts]) for r in results],
            "energy_balance_residuals": [r.balance_residual for r in results],
            "inequality_violations": [r.inequality_violations for r in results],
        }


def sweep_of(finding: Finding | None) -> TurnpikeSweep | None:
    """The sweep behind a turnpike finding (None for any other finding, or when no sweep ran)."""
    payload = finding.payload if finding is not None else None
    return payload if isinstance(payload, TurnpikeSweep) else None


def advice_for(finding: Finding) -> str | None:
    """Advice matching why the finding's OCP solves failed (None when none failed, or no sweep)."""
    sweep = sweep_of(finding)
    return solver_advice(sweep.failed_statuses) if sweep else None


@dataclass(frozen=True)
class Verdict:
    status: Status
    evidence: str
    rule: str
    rule_text: str
    trend: Trend | None = None
    tolerance: float = 0.0
    counterexample: dict | None = None


RULE_BOUND = ("theorem-15-bound: Theorem 15 (sum turnpike) applies (dissipation independent of u, Assumption 8 "
              "holds, C finite); passed when every sum with N >= k1 + k2 is <= C + tol and the sums do not grow, "
              "failed when one exceeds C + tol")
RULE_FIT = (f"growth-fit: no bound applies; over N >= N_max/{FIT_WINDOW}, growing when the last two per-step rates "
            f"dS/dN are positive and the later is >= {RATE_HOLD} times the earlier, or the last step of the sweep adds "
            f">= {GROWING_SHARE} S(N_max); bounded when it adds <= {BOUNDED_SHARE} S(N_max) (or less than tol); "
            f"a verdict needs at least three horizons spanning >= {MIN_SPAN}x; growth is failed only for linear "
            "models (global optima)")


def decide(ctx, results, bound, estimate: ManifoldConstant, why_not) -> Verdict:
    horizons = [r.N for r in results]
    sums = [r.sum_dist2 for r in results]
    table = ", ".join(f"N={N}: {S:.4g}" for N, S in zip(horizons, sums))
    failed = [r for r in results if not r.best.success]
    if failed:
        status = failed[0].best.status
        solver = solver_label(failed[0].best.engine)
        return Verdict(Status.INCONCLUSIVE, f"{solver} did not solve N = {[r.N for r in failed]} from any start "
                       f"({status}); {advice(status)}", "solver", "no verdict without converged solves")
    dH = float(ctx.compiled.H(ctx.problem.xN)) - float(ctx.compiled.H(ctx.problem.x0))
    c = estimate.c
    tol = _sum_tolerance(ctx, c, dH, [r.best.cost for r in results])
    trend = growth_trend(horizons, sums, tol)
    linear = ctx.model.linear is not None
    if why_not is None and bound is not None and c > 0:
        return _by_bound(ctx, results, bound, estimate, trend, tol, table)
    reason = why_not or ("the construction of Theorem 15's C failed (IPOPT solved no pair of legs)"
                         if bound is None else "c = 0")
    span = max(horizons) / min(horizons)
    if trend.kind == "too-few" or span < MIN_SPAN or len(horizons) < 3:
        wanted = [min(horizons) * 2**i for i in range(5)]
        return Verdict(Status.INCONCLUSIVE, f"{reason}; the growth fit needs at least three horizons spanning "
                       f">= {MIN_SPAN}x, three of them in N >= N_max/{FIT_WINDOW} (these span {span:g}x): give e.g. "
                       f"horizons={tuple(wanted)}; sums {table}",
                       "growth-fit", RULE_FIT, trend, tol)
    if trend.kind == "growing":
        ce = {"horizons": horizons, "sum_dist2": sums, "x0": list(ctx.problem.x0), "xN": list(ctx.problem.xN)}
        if linear:
            return Verdict(Status.FAILED, f"{reason}; the sums grow along the global optima of the QP: "
                           f"{trend.describe()}; {table}", "growth-fit", RULE_FIT, trend, tol, ce)
        return Verdict(Status.INCONCLUSIVE, f"{reason}; the sums grow along the best optima found (best of K starts, "
                       f"not proved global): {trend.describe()}; {table}", "growth-fit", RULE_FIT, trend, tol, ce)
    if trend.kind == "undecided":
        return Verdict(Status.INCONCLUSIVE, f"{reason}; the trend is undecided ({trend.describe()}); horizons up "
                       f"to N = {16 * max(horizons)} would settle it; {table}", "growth-fit", RULE_FIT, trend, tol)
    return Verdict(Status.PASSED, f"{reason}, so no bound C; the sums stay bounded: {trend.describe()}; {table}",
                   "growth-fit", RULE_FIT, trend, tol)


def _by_bound(ctx, results, bound, estimate, trend, tol, table) -> Verdict:
    C = bound.C(estimate.c)
    covered = [r for r in results if r.N >= bound.k1 + bound.k2]    # C covers N >= k1 + k2 only
    above = [r for r in covered if r.sum_dist2 > C + tol]
    how = "certified" if estimate.rigorous else "a sampled estimate, so C is numerical evidence"
    if above:
        r = above[0]
        ce = {"N": r.N, "x0": list(ctx.problem.x0), "xN": list(ctx.problem.xN), "sum_dist2": r.sum_dist2, "C": C,
              "cost": r.best.cost, "C1": bound.C1}
        if r.best.cost > bound.C1 + COST_TOLERANCE * (1 + abs(bound.C1)):
            return Verdict(Status.INCONCLUSIVE, f"at N = {r.N} the best optimum costs {r.best.cost:.8g} > C1 = "
                           f"{bound.C1:.8g}, so it is not optimal (the construction is cheaper) and its sum "
                           f"{r.sum_dist2:.4g} > C = {C:.4g} says nothing", "theorem-15-bound", RULE_BOUND, trend, tol)
        return Verdict(Status.FAILED, f"at N = {r.N} the sum {r.sum_dist2:.6g} exceeds C + tol = {C:.6g} + {tol:.2g} "
                       f"of Theorem 15 (sum turnpike) (c = {estimate.c:.6g}, {how}); {table}", "theorem-15-bound",
                       RULE_BOUND, trend, tol, ce)
    if trend.kind == "growing":
        return Verdict(Status.INCONCLUSIVE, f"every sum is <= C = {C:.4g}, but they grow ({trend.describe()}), "
                       f"which contradicts Theorem 15: horizons beyond N = {16 * max(r.N for r in results)} would "
                       f"settle it; {table}", "theorem-15-bound", RULE_BOUND, trend, tol)
    span = "" if covered else f" (no horizon reaches k1 + k2 = {bound.k1 + bound.k2}, so C bounds none)"
    return Verdict(Status.PASSED if covered else Status.INCONCLUSIVE,
                   f"every sum with N >= k1 + k2 = {bound.k1 + bound.k2} is <= C + tol = {C:.4g} + {tol:.2g} "
                   f"(Theorem 15 (sum turnpike), C1 = {bound.C1:.6g}, c = {estimate.c:.6g}, {how}){span}; "
                   f"trend: {trend.describe()}; {table}", "theorem-15-bound", RULE_BOUND, trend, tol)


def _roundoff(value: float, floor: float = ROUNDOFF) -> str:
    """A residual as printed: below ``floor`` it is round-off, shown as the bound (so the report
    reads the same on every machine; the JSON keeps the value)."""
    return f"< {floor:g}" if abs(value) < floor else f"{value:.2g}"


def _range_text(r: HorizonResult) -> str:
    """The sum's range over the optimal set as the table shows it (nothing when it is a point)."""
    found = r.sum_dist2_range
    if not found:
        return ""
    if found.maxima_tried and not found.maxima_converged:
        return (f" (optimal set: min {found.low:.6g}; none of the {found.maxima_tried} maximisations converged, so "
                "the sum may grow without bound on it)")
    return "" if found.low == found.high else f" (optimal set: min {found.low:.6g}, largest found {found.high:.6g})"


def _table(results) -> str:
    """Markdown table of the sweep: the best start, how the starts agreed, the gap, the sums."""
    rows = ["| N | best cost | lower bound | gap | sum dist^2 | starts (converged / reached best / tried) | "
            "winning start | solver status | energy-balance residual |", "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        b, s = r.best, r.solve
        rng = _range_text(r)
        if not b.success:      # an infeasible iterate has no cost, gap or sum worth printing
            rows.append(f"| {r.N} | — (no start succeeded) | {s.lower_bound:.8g} | — | — | {len(s.converged)} / 0 / "
                        f"{len(s.attempts)} | {b.start} | {b.status} | — |")
            continue
        rows.append(f"| {r.N} | {b.cost:.8g} | {s.lower_bound:.8g} | {s.gap:.3g} | {r.sum_dist2:.6g}{rng} | "
                    f"{len(s.converged)} / {s.reached_best} / {len(s.attempts)}{' (convex QP)' if s.convex else ''} | "
                    f"{b.start} | {b.status} | {_roundoff(r.balance_residual)} |")
    return "\n".join(rows)


def _constant_on_visited_region(ctx: SchemeContext, results, bound: TurnpikeBound | None = None):
    """c for the trajectories (Assumption 14: they stay in a compact K in V): on R^n for
    linear F, on V when the best optima stay in V, else on the box they visit."""
    visited = np.vstack([r.best.x for r in results if r.best.success] or [np.zeros((1, ctx.model.n))])
    inside = bool(ctx.region.contains(visited).all())
    if inside or ctx.model.linear is not None:
        note = [] if inside else [
            f"The optimal trajectories leave V = {ctx.region.describe()}; c holds on all of R^n (linear F)."]
        return manifold_constant(ctx), note
    region = Box.around(list(visited) + [ctx.region.lower, ctx.region.upper], ctx.model.n, margin=0.1, scale=1.0)
    return manifold_constant(ctx, region), [
        f"The best optima leave V = {ctx.region.describe()}; c{' and C were' if bound else ' was'} recomputed on "
        f"the box they visit, {region.describe()}."]


def _warnings(ctx: SchemeContext, results) -> list[str]:
    out = []
    for r in results:
        s = r.solve
        if not r.best.success:     # an infeasible iterate's cost and balance say nothing
            continue
        if r.best.cost < s.lower_bound - COST_TOLERANCE * (1 + abs(s.lower_bound)):
            out.append(f"Warning: at N = {r.N} the cost {r.best.cost:.8g} is below the energy lower bound "
                       f"{s.lower_bound:.8g}, which the energy balance forbids.")
        if not s.convex and s.reached_best < len(s.converged):
            out.append(f"At N = {r.N}, {len(s.converged) - s.reached_best} of {len(s.converged)} converged starts "
                       f"ended at local minima above the best cost (spread {s.spread:.3g}); the best came from "
                       f"'{r.best.start}'.")
        if r.balance_residual > BALANCE_TOLERANCE:
            out.append(f"Warning: the energy-balance sum misses by {r.balance_residual:.3g} (relative) at N = {r.N}.")
        if r.inequality_violations:
            out.append(f"Warning: the dissipation inequality fails at {r.inequality_violations} steps for N = {r.N}.")
    return out


SPEC = PropertySpec(NAME, GROUP, {None: "Definition 12, Theorem 15 (sum turnpike)"},
                    check, after=("assumption_8",))


