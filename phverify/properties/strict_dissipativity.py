"""Strict dissipativity of the DT-OCP (paper, Definition 2) with storage S = H and
alpha(s) = h c^2 s^2:

    H(x_{k+1}) - H(x_k) <= l(x_k, u_k) - h c^2 dist(x_k, M)^2.

DDR (Theorem 9): by the energy balance the slack is h(||F(x)||^2 - c^2 dist^2) >= 0, so
with an exact energy balance and an exact c (linear F) this is ``proved``; otherwise
the inequality is evaluated at many (x, u) in V x U (vectorised) and Hypothesis
searches for a violation -> ``passed`` with the numbers.

Midpoint (Proposition 4): if ran B is not inside ker R^{1/2} Q J_-^{-1}, the paper's
counterexample N = 1, x0 in ran B outside the kernel, xN = -x0, h B u0 = -2 x0 has zero
cost and zero dissipation but dist(x0, M) > 0, so no K_inf function alpha works: it
is built and verified in exact arithmetic -> ``failed``. If ran B is inside the
kernel, the dissipation is h||F(x)||^2 for every u and the DDR argument applies.
"""
from __future__ import annotations

import dataclasses
import os
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy as sp
from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis import strategies as st

from phverify.core.findings import Finding, Status, vector_text
from phverify.numeric.compile import batch
from phverify.properties.assumption_8 import ManifoldConstant, manifold_constant
from phverify.properties.spec import PropertySpec, SchemeContext, manifold_of, theorem_9_hypotheses

NAME = "strict_dissipativity"
GROUP = "dissipativity"
SAMPLES = 100_000
HYPOTHESIS_POINTS = 300          # points (x, u) the Hypothesis search tries, in batches evaluated at once:
HYPOTHESIS_BATCH = 10            # Hypothesis's own cost per example is ten times that of the slack at a point,
HYPOTHESIS_FLOATS = 400          # and an example holds at most about this many floats (its buffer is bounded)
HYPOTHESIS_MAX_DIMENSION = 800  # points of more coordinates are beyond one example's buffer (8 KiB: 900 floats
                                # generate, 1000 do not), so the search is skipped and says so
HYPOTHESIS_ALL_FLOATS = 10_000   # floats the whole search draws at most (~2 s): from n ~ 40 on, fewer examples
SAMPLE_FLOATS = 10_000_000       # floats of the vectorised samples at most (80 MB a copy): from n ~ 100 on, fewer
CURVED_SAMPLES = 500              # on a curved M every distance is a nearest-point solve
CURVED_HYPOTHESIS_POINTS = 30
TOLERANCE = 1e-9          # relative to the size of the terms
REFINE_ROUNDS = 5         # times a refuted sampled c is lowered and the search repeated
REFINE_MARGIN = 0.9       # the lowered c: this share of the largest c the violating point allows
DEFAULT_INPUT_BOUND = 10.0


def input_bound(ctx: SchemeContext) -> np.ndarray:
    """The sampled input box: the problem's bound of each input, DEFAULT_INPUT_BOUND where it has none."""
    m = ctx.model.m
    bounds = ctx.problem.input_bounds(m) if ctx.problem else np.full(m, np.inf)
    return np.where(np.isfinite(bounds), bounds, DEFAULT_INPUT_BOUND)


def slack(ctx: SchemeContext, c: float, X: np.ndarray, U: np.ndarray) -> np.ndarray:
    """(l - alpha(dist)) - (H(x+) - H(x)), scaled by the size of the terms; >= -TOLERANCE when it holds."""
    f = ctx.compiled
    Xn = batch(f.step, X, U)
    dH = (batch(f.H, Xn) - batch(f.H, X)).ravel()
    cost = batch(f.stage_cost, X, U).ravel()
    alpha = float(ctx.model.step) * c**2 * manifold_of(ctx).distance(X) ** 2
    scale = 1.0 + np.abs(dH) + np.abs(cost) + alpha
    return (cost - alpha - dH) / scale


def sampled_search(ctx: SchemeContext, c: float) -> dict:
    """Vectorised samples of V x U, then a Hypothesis search (shrinking) for a violation."""
    rng = ctx.rng(NAME, "samples")
    ub = input_bound(ctx)
    count = min(SAMPLES, SAMPLE_FLOATS // (ctx.model.n + ctx.model.m)) if manifold_of(ctx).is_subspace \
        else CURVED_SAMPLES
    X = ctx.region.sample(count - 1, rng)
    U = rng.uniform(-ub, ub, size=(len(X), ctx.model.m))
    values = slack(ctx, c, X, U)
    worst = int(np.argmin(values))
    points = HYPOTHESIS_POINTS if manifold_of(ctx).is_subspace else CURVED_HYPOTHESIS_POINTS
    dimension = ctx.model.n + ctx.model.m
    batch = hypothesis_batch(dimension)
    examples = max(1, min(-(-points // batch), HYPOTHESIS_ALL_FLOATS // (batch * dimension)))
    result = {"samples": len(X), "worst_slack": float(values[worst]), "input_bound": ub.tolist(),
              "counterexample": None, "hypothesis_examples": examples, "hypothesis_batch": batch,
              "hypothesis_points": None}
    if values[worst] < -TOLERANCE:
        result["counterexample"] = one_step(ctx, X[worst], U[worst])
        return result
    if dimension > HYPOTHESIS_MAX_DIMENSION:      # Hypothesis cannot generate one such point
        result.update(hypothesis_examples=0, hypothesis_points=0,
                      hypothesis_skipped=f"a point (x, u) has {dimension} coordinates, more than one Hypothesis "
                                         f"example holds ({HYPOTHESIS_MAX_DIMENSION})")
        return result
    found, result["hypothesis_points"] = hypothesis_search(ctx, c, ub, examples, batch)
    if found:
        result["counterexample"] = dict(one_step(ctx, np.array(found["x0"]), np.array(found["u"])),
                                        slack=found["slack"])
    return result


def one_step(ctx: SchemeContext, x0: np.ndarray, u: np.ndarray) -> dict:
    """A replayable counterexample (x0, u, xN = f(x0, u), N = 1)."""
    xN = np.array(ctx.compiled.step(x0, u)).ravel()
    return {"x0": x0.tolist(), "u": u.tolist(), "xN": xN.tolist(), "N": 1}


def hypothesis_text(search: dict) -> str:
    """What the Hypothesis search covered, for the evidence: its parenthesis is left open for the caller."""
    if search.get("hypothesis_skipped"):
        return f"no Hypothesis search ({search['hypothesis_skipped']}"
    return (f"{search['hypothesis_examples']} Hypothesis examples of {search['hypothesis_batch']} points "
            f"({search['hypothesis_points']} distinct")


def hypothesis_batch(dimension: int) -> int:
    """Points per Hypothesis example for points (x, u) of this many coordinates."""
    return max(1, min(HYPOTHESIS_BATCH, HYPOTHESIS_FLOATS // dimension))


def hypothesis_search(ctx: SchemeContext, c: float, ub: np.ndarray, examples: int, batch: int = HYPOTHESIS_BATCH) \
        -> tuple[dict | None, int]:
    """A Hypothesis search (with shrinking) over ``examples`` batches of ``batch`` distinct points of
    V x U: (the worst point of the last, shrunk, failing batch, or None; how many distinct points were
    evaluated — Hypothesis repeats points across examples, so this is what the search covered)."""
    lo, hi = ctx.region.lower, ctx.region.upper
    xs = st.tuples(*[st.floats(a, b, allow_nan=False) for a, b in zip(lo, hi)])
    us = st.tuples(*[st.floats(-float(b), float(b), allow_nan=False) for b in ub])
    batches = st.lists(st.tuples(xs, us), min_size=batch, max_size=batch, unique=True)
    failures, seen = [], set()

    @seed(ctx.int_seed(NAME, "hypothesis"))
    @settings(max_examples=examples, database=None, deadline=None, derandomize=False,
              phases=[Phase.generate, Phase.shrink], suppress_health_check=list(HealthCheck), print_blob=False)
    @given(batches)
    def probe(points):
        seen.update(points)
        X, U = np.array([p[0] for p in points]), np.array([p[1] for p in points])
        values = slack(ctx, c, X, U)
        worst = int(np.argmin(values))
        if values[worst] < -TOLERANCE:
            failures.append({"x0": X[worst].tolist(), "u": U[worst].tolist(), "slack": float(values[worst])})
            raise AssertionError("violation")

    try:
        with _hypothesis_home_outside_the_working_directory():
            probe()
    except AssertionError:
        return (failures[-1] if failures else None), len(seen)
    return None, len(seen)


@contextmanager
def _hypothesis_home_outside_the_working_directory():
    """Hypothesis keeps a ``.hypothesis/`` folder in the working directory even without a database;
    a check must leave the user's directory as it was, so the folder goes to the user's cache
    (``$XDG_CACHE_HOME/phverify``, else ``~/.cache/phverify``) for the search and back after it."""
    import hypothesis.configuration as configuration
    previous = vars(configuration).get("__hypothesis_home_directory")
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "phverify" / "hypothesis"
    configuration.set_hypothesis_home_dir(cache)
    try:
        yield
    finally:
        configuration.set_hypothesis_home_dir(previous)


def check(ctx: SchemeContext) -> Finding:
    """Theorem 9 when the model's dissipation does not depend on u (DDR); Proposition 4's
    decision when it does and the model is linear (midpoint); else sampled evidence only."""
    if ctx.manifold_is_everything():
        return _vacuous(ctx)
    linear, energy = ctx.model.linear is not None, ctx.prior("energy_balance")
    if linear and energy is not None and energy.status is Status.FAILED:
        return _linear_decision(ctx)          # no energy balance: decide on the supply minus the stored energy
    if not ctx.model.dissipation_depends_on_input:
        return _ddr(ctx)
    if linear:
        return _midpoint(ctx) if ctx.model.proposition_4 else _linear_decision(ctx)
    return _sampled_only(ctx)


def _linear_decision(ctx: SchemeContext) -> Finding:
    """A linear scheme whose dissipation depends on u, other than the midpoint rule, or one whose
    energy balance fails: the exact decision of l(x, u) - (H(x+) - H(x)) >= c^2 dist(x, M)^2 (the
    dissipation inequality with storage H) from the Schur complement of that quadratic form
    (phverify.certify.linear_decision; it is the dissipation form d when the energy balance holds),
    with the sampled search beside it. No result of the paper covers such a scheme, so a failure
    is an outcome (no ``expected_by``)."""
    from phverify.certify.linear_decision import decide
    from phverify.properties.energy_balance import quadratic_residual_matrix
    L = ctx.model.linear
    assert L is not None, "check() routes only linear models here"
    energy = ctx.prior("energy_balance")
    if ctx.model.rounded:
        if not ctx.model.exact_dissipation_kernel:
            return Finding(NAME, Status.INCONCLUSIVE, "the model's matrices are roundings "
                           f"({ctx.model.rounded}) and its dissipation form has no exact kernel: no exact decision")
        W = L.W          # decide on d itself: its kernel is exact, l - (H(x+) - H(x)) carries the rounding
    else:
        W = L.W - quadratic_residual_matrix(ctx.model)      # l - (H(x+) - H(x)) = d - r
    decision = decide(W, manifold_of(ctx).normal, ctx.model.n)
    estimate = manifold_constant(ctx)
    search = sampled_search(ctx, estimate.c)
    details = {**_details(estimate, search), "decision": decision.to_json()}
    unpredicted = (f"no result of the paper covers the {ctx.model.scheme} scheme's strict dissipativity (its "
                   "dissipation depends on u and it is not the midpoint rule of Proposition 4): an outcome")
    if decision.status == "failed":
        x, u = decision.counterexample if decision.counterexample else (None, None)
        counterexample = {"x0": [str(v) for v in x], "u": [str(v) for v in u], "N": 1} if x is not None else None
        details["counterexample"] = counterexample
        return Finding(NAME, Status.FAILED if counterexample else Status.INCONCLUSIVE,
                       decision.evidence + " (storage H)", details, observation=unpredicted,
                       notes=_smallest_manifold(ctx, decision))
    if decision.status == "proved" and energy is not None and energy.status is Status.PROVED:
        return Finding(NAME, Status.PROVED, decision.evidence + " (storage H: the energy balance is proved)", details,
                       observation=unpredicted)
    return Finding(NAME, Status.PASSED if decision.status in ("proved", "passed") else Status.INCONCLUSIVE,
                   decision.evidence, details, observation=unpredicted)


def _smallest_manifold(ctx: SchemeContext, decision) -> list[str]:
    """Where (*) fails only because M is too small: it holds w.r.t. ker S (S the Schur complement of a
    PSD dissipation form), the smallest subspace it can hold for; said with whether ker S lies in
    M_0 = ker R^{1/2} Q, where the continuous-time system dissipates nothing."""
    kernel = decision.kernel_schur
    if not decision.exact or decision.schur is None or not ctx.model.system.is_linear:
        return []
    RQ = ctx.model.system.R * ctx.model.system.Q
    inside = all((RQ * v).is_zero_matrix for v in kernel)
    return [f"The inequality does hold w.r.t. ker S (dimension {len(kernel)}, S the Schur complement of the "
            "dissipation form), the smallest subspace it can hold for; ker S "
            + ("lies in" if inside else "is not contained in") + " M_0 = ker R^(1/2) Q."]


def _vacuous(ctx: SchemeContext) -> Finding:
    """M = R^n (F = 0): dist(x, M) = 0 for every x, so the inequality holds with alpha = 0 and says
    nothing; decided before any c is estimated (a sampled ||F|| / dist would be 0 / 0)."""
    estimate = manifold_constant(ctx)
    details = {"c": 0.0, "c_certified": None, "alpha": "h c^2 s^2", "storage": "H", "c_method": estimate.method,
               "sampled": None, "counterexample": None}
    return Finding(NAME, Status.VACUOUS, "M = R^n (F = 0), so dist(x, M) = 0 for every x and the inequality holds "
                   "with alpha = 0: true and empty (no strict dissipativity w.r.t. a proper manifold)", details,
                   expected_by="M = R^n (no dissipation)", result="Definition 2 (strict dissipativity), vacuous")


def supplied_minus_stored(ctx: SchemeContext, X: np.ndarray, U: np.ndarray) -> np.ndarray:
    """l(x, u) - (H(x+) - H(x)) at each point: the dissipated energy d(x, u) by the energy balance."""
    f = ctx.compiled
    Xn = batch(f.step, X, U)
    return batch(f.stage_cost, X, U).ravel() - (batch(f.H, Xn) - batch(f.H, X)).ravel()


@dataclass(frozen=True)
class Searched:
    """The outcome of :func:`searched`: the constant used, the search's result, the sampled c it
    started from, notes on how c was lowered, and whether a remaining violation refutes only the
    estimate of c (not strict dissipativity)."""

    estimate: ManifoldConstant
    search: dict
    first_c: float
    notes: list[str]
    only_the_estimate: bool


def searched(ctx: SchemeContext) -> Searched:
    """The constant c and the search for a violation of the inequality with alpha = h c^2 s^2.

    A violation at (x, u) says d(x, u) < h c^2 dist^2(x, M). When c is a sampled estimate (not
    exact, not certified), that refutes the estimate, not strict dissipativity: c is lowered to
    REFINE_MARGIN sqrt(d / (h dist^2)) at the violating point and the search runs again (at most
    REFINE_ROUNDS times); the lowered c replaces the shared estimate, so the turnpike's bound C
    uses it too. A violation with d = 0 at dist > 0 (no c > 0 can hold there), or one against a
    rigorous c, stays a counterexample."""
    estimate = manifold_constant(ctx)
    search = sampled_search(ctx, estimate.c)
    first, method = estimate.c, estimate.method
    for _ in range(REFINE_ROUNDS):
        ce = search["counterexample"]
        if not ce or estimate.rigorous:
            break
        d, dist = _dissipation_and_distance(ctx, ce)
        if d <= TOLERANCE * (1 + abs(d)) or dist == 0:
            break                          # nothing to lower c to: the violation is decided below
        c = REFINE_MARGIN * float(np.sqrt(d / (float(ctx.model.step) * dist**2)))
        estimate = dataclasses.replace(
            estimate, c=c, sampled=c,
            method=f"{method}; lowered from the sampled {first:.6g} to {c:.6g}: the strict-dissipativity "
                   f"search found ||F(x)|| < c dist(x, M) at x = {list(ce['x0'])}")
        search = sampled_search(ctx, c)
    notes = []
    if estimate.c != first:
        ctx.facts.constants[None if ctx.model.linear is not None else ctx.region] = estimate
        notes.append(f"The sampled estimate c = {first:.6g} of Assumption 8 was refuted by the search (a point with "
                     f"||F(x)|| < c dist(x, M)), so c was lowered to {estimate.c:.6g} and the search repeated; a "
                     "sampled c is an upper estimate of the true constant.")
    ce = search["counterexample"]
    only_the_estimate = False
    if ce and not estimate.rigorous:
        d, dist = _dissipation_and_distance(ctx, ce)
        # nothing dissipated at a positive distance from M: no c > 0 holds there, a real counterexample
        only_the_estimate = not (d <= TOLERANCE * (1 + abs(d)) and dist > 0)
    return Searched(estimate, search, first, notes, only_the_estimate)


def _dissipation_and_distance(ctx: SchemeContext, ce: dict) -> tuple[float, float]:
    """d(x, u) and dist(x, M) at a counterexample."""
    x, u = np.array([ce["x0"]], dtype=float), np.array([ce["u"]], dtype=float)
    return float(supplied_minus_stored(ctx, x, u)[0]), float(manifold_of(ctx).distance(x)[0])


def _refuted_estimate(outcome: Searched) -> Finding | None:
    """INCONCLUSIVE when the search still refutes a sampled c after REFINE_ROUNDS lowerings: a
    violation of an estimate is no counterexample to strict dissipativity (a violation with nothing
    dissipated off M is, and stays a failure)."""
    estimate, search, first = outcome.estimate, outcome.search, outcome.first_c
    ce = search["counterexample"]
    if not ce or not outcome.only_the_estimate:
        return None
    lowered = f"lowered from {first:.6g} to {estimate.c:.6g}" if estimate.c != first else f"c = {estimate.c:.6g}"
    return Finding(NAME, Status.INCONCLUSIVE, f"the search keeps refuting the sampled c ({lowered}; last violation at "
                   f"x = {ce['x0']}): without a certified c the inequality is undecided; certify c on a smaller box "
                   "(bound the states) or give more samples", _details(estimate, search, ce))


def _sampled_only(ctx: SchemeContext) -> Finding:
    outcome = searched(ctx)
    estimate, search = outcome.estimate, outcome.search
    undecided = _refuted_estimate(outcome)
    if undecided:
        return undecided
    if search["counterexample"]:
        ce = search["counterexample"]
        return Finding(NAME, Status.FAILED, f"the dissipation inequality fails at x = {ce['x0']}, u = {ce['u']}",
                       _details(estimate, search, ce))
    return Finding(NAME, Status.PASSED, f"no violation on {search['samples']} samples and {hypothesis_text(search)}; "
                   "no theorem of the paper covers a u-dependent dissipation of a nonlinear model)",
                   _details(estimate, search))


def _details(estimate, search, counterexample=None) -> dict:
    return {"c": estimate.c, "c_certified": estimate.c if estimate.exact else estimate.certified,
            "alpha": "h c^2 s^2", "storage": "H", "c_method": estimate.method,
            "sampled": search, "counterexample": counterexample}


def _ddr(ctx: SchemeContext) -> Finding:
    outcome = searched(ctx)
    estimate, search, lowered = outcome.estimate, outcome.search, outcome.notes
    undecided = _refuted_estimate(outcome)
    if undecided:
        return undecided
    if search["counterexample"]:
        ce = dict(search["counterexample"])
        return Finding(NAME, Status.FAILED, f"the dissipation inequality fails at x = {ce['x0']}, u = {ce['u']}",
                       _details(estimate, search, ce))
    energy = ctx.prior("energy_balance")
    exact = estimate.rigorous and energy is not None and energy.status is Status.PROVED
    notes = lowered + _assumption_notes(ctx, estimate)
    hypotheses, _ = theorem_9_hypotheses(ctx)
    direct = hypotheses != "hold"
    why_direct = "Theorem 9 does not apply" if hypotheses == "fail" else "Theorem 9's hypotheses are not established"
    where = f"{search['samples']} fresh samples (independent of those that estimated c) of V x " \
            f"{_input_box(search['input_bound'])} and {hypothesis_text(search)}; " \
            f"worst relative slack {search['worst_slack']:.3g})"
    formulas = [("\\alpha(s)", f"h c^2 s^2,\\ c = {estimate.c:.6g}")]
    applied = f"Definition 2 (strict dissipativity), checked directly: {why_direct}" if direct else None
    if exact:
        region = f"the exact c = {estimate.c:.6g} of the linear F on R^n" if estimate.exact else \
            f"c = {estimate.c:.6g} certified on V = {ctx.region.describe()} (interval arithmetic), so on V x R^m"
        how = (f"Definition 2 directly ({why_direct} here)" if direct else
               "Theorem 9 (DDR strictly dissipative w.r.t. M)")
        return Finding(NAME, Status.PROVED,
                       f"{how}: the proved energy balance gives slack "
                       f"h(||F(x)||^2 - c^2 dist^2) >= 0 with {region}; confirmed on {where}",
                       _details(estimate, search), formulas, notes, result=applied)
    return Finding(NAME, Status.PASSED, f"inequality holds with c = {estimate.c:.6g} on {where}",
                   _details(estimate, search), formulas, notes, result=applied)


def _input_box(bounds) -> str:
    if len(set(bounds)) == 1:
        return f"[-{bounds[0]:g}, {bounds[0]:g}]^m"
    return " x ".join(f"[-{b:g}, {b:g}]" for b in bounds)


def _assumption_notes(ctx: SchemeContext, estimate) -> list[str]:
    """Say when the inequality holds although Theorem 9's hypotheses do not."""
    notes = []
    a1 = ctx.prior("assumption_8")
    if a1 is not None and a1.status in (Status.FAILED, Status.NOT_APPLICABLE):
        notes.append("Assumption 8 " + ("fails" if a1.status is Status.FAILED else "does not apply") + " here ("
                     + a1.evidence.split(": the case is outside")[0] + "), so Theorem 9 does not apply; the "
                     "inequality was checked directly.")
    if estimate.c == 0 and not ctx.manifold_is_everything():
        notes.append("c = 0: alpha = h c^2 s^2 vanishes, so the inequality holds without saying anything about "
                     "strictness.")
    if not ctx.model.theorems_apply:
        notes.append("Theorem 9 is proved for quadratic H (Proposition 7's DDR); for this Hamiltonian the "
                     "inequality is numerical evidence on samples.")
    return notes


def proposition_4_counterexample(ctx: SchemeContext) -> dict | None:
    """Exact (x0, u0, xN) of Proposition 4's proof, or None when ran B is inside M."""
    model, M = ctx.model, manifold_of(ctx)
    h, B, L = model.step, model.system.B, model.linear
    assert L is not None, "Proposition 4 is about the midpoint rule of a linear system"
    ub = input_bound(ctx)
    for j in range(B.cols):
        b = B[:, j]
        if all(v == 0 for v in M.normal * b):
            continue
        scale = sp.Rational(1)
        while 2 * scale / h > ub[j]:   # keep |u0| = 2 scale / h within the input's bound
            scale /= 2
        x0 = scale * b
        u0 = sp.zeros(model.m, 1)
        u0[j] = -2 * scale / h
        x1, y, dissipation = L.exact_step(x0, u0)      # exact: x1 = A x0 + Bd u0, y, d = z^T W z
        cost = h * (u0.T * y)[0, 0]
        return {"x0": [float(v) for v in x0], "u": [float(v) for v in u0], "xN": [float(v) for v in x1], "N": 1,
                "exact": {"x0": [str(v) for v in x0], "u": [str(v) for v in u0], "xN": [str(v) for v in x1]},
                "xN_is_minus_x0": bool(x1 == -x0),
                "cost": str(cost),
                "dissipation": str(dissipation),
                "dist_x0_M": float(M.distance(np.array([[float(v) for v in x0]]))[0])}
    return None


def _midpoint(ctx: SchemeContext) -> Finding:
    estimate = manifold_constant(ctx)
    search = sampled_search(ctx, estimate.c)
    ce = proposition_4_counterexample(ctx)
    if ce is not None:
        verified = ce["xN_is_minus_x0"] and ce["cost"] == "0" and ce["dissipation"] == "0" and ce["dist_x0_M"] > 0
        note = ("Proposition 4: with N = 1, x0 in ran B but not in M and xN = -x0, the only admissible control "
                "h B u0 = -2 x0 has cost 0 and dissipates 0, while dist(x0, M) > 0; the dissipation inequality "
                "would need alpha(dist(x0, M)) <= 0, which no K_inf function satisfies. Replay: apply u0 "
                f"= {vector_text(ce['exact']['u'])} at x0 = {vector_text(ce['exact']['x0'])}; the midpoint step gives "
                f"x1 = {vector_text(ce['exact']['xN'])}.")
        hyp = search["counterexample"]
        exact = ce["exact"]
        evidence = (f"Proposition 4 counterexample (exact arithmetic): x0 = {vector_text(exact['x0'])}, u = "
                    f"{vector_text(exact['u'])}, xN = {vector_text(exact['xN'])}, cost {ce['cost']}, dissipation "
                    f"{ce['dissipation']}, dist(x0, M) = {ce['dist_x0_M']:.4g}"
                    + (f"; Hypothesis also found a violation of the alpha = h c^2 s^2 inequality at x = "
                       f"{vector_text(hyp['x0'])}, u = {vector_text(hyp['u'])}" if hyp else ""))
        status = Status.FAILED if verified else Status.INCONCLUSIVE
        return Finding(NAME, status, evidence, {**_details(estimate, search, ce), "hypothesis_counterexample": hyp},
                       notes=[note], expected_by="Proposition 4 (midpoint rule)" if verified else None)
    if search["counterexample"]:
        return Finding(NAME, Status.FAILED, f"the dissipation inequality fails at {search['counterexample']}",
                       _details(estimate, search, search["counterexample"]))
    energy = ctx.prior("energy_balance")
    exact = energy is not None and energy.status is Status.PROVED
    return Finding(NAME, Status.PROVED if exact else Status.PASSED,
                   "ran B lies in ker R^(1/2) Q J_-^(-1) (exact), so Proposition 4's counterexample (x0 in ran B off "
                   "M) does not exist and the midpoint dissipation equals h||F(x)||^2 for "
                   f"every u and the inequality holds with c = {estimate.c:.6g} (Proposition 4, 'if' direction); "
                   f"confirmed on {search['samples']} samples", _details(estimate, search))


SPEC = PropertySpec(NAME, GROUP, {"midpoint": "Definition 2, Proposition 4 (midpoint strict dissipativity)",
             "ddr": "Definition 2, Theorem 9 (DDR strictly dissipative w.r.t. M)",
             None: "Definition 2 (strict dissipativity)"},
                    check, requires=("energy_balance",), after=("assumption_8",))
