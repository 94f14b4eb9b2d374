"""Assumption 8 of the paper for F(x) = R(x)^{1/2} Q J_-(x)^{-1} x:

1) F is C^2;  2) M != {} and dim ker DF(x) = s on a neighbourhood of M with 0 < s < n;
3) the estimate c dist(x, M) <= ||F(x)|| on a region V (Lemma 5 of Karsai et al.).

For linear F the estimate holds on all of R^n with c the smallest non-zero singular
value of F's matrix, certified in exact arithmetic. For nonlinear F over a subspace M,
F = A(x) N x and c is certified on V by interval branch-and-bound
(:mod:`phverify.certify.constant`); the sampled minimum of ||F(x)|| / dist(x, M) (samples plus
local minimisation) is kept beside it as a cross-check. A ``failed`` finding always
names a witness point; what cannot be decided either way is ``inconclusive``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize as so
import sympy as sp

from phverify.certify.constant import certified_constant
from phverify.certify.linear_constant import certified_linear_constant
from phverify.certify.positivity import positive
from phverify.core.findings import Finding, Status
from phverify.core.hamiltonian import NON_SMOOTH
from phverify.core.region import Box
from phverify.numeric.compile import batch
from phverify.properties.manifold import gram_of
from phverify.properties.spec import PropertySpec, SchemeContext, manifold_of

NAME = "assumption_8"
GROUP = "manifold"
C_SAMPLES = 20000          # samples of V for c when M is a subspace (cheap distances)
C_SAMPLES_NONLINEAR = 400  # samples when dist needs a nearest-point solve
CURVED_REFINEMENT_ITERATIONS = 5   # L-BFGS-B iterations per refinement on a curved M (each needs nearest points)
MIN_DISTANCE = 1e-6        # points closer to M are left out of the ratio ||F|| / dist


@dataclass(frozen=True)
class ManifoldConstant:
    """c with c dist(x, M) <= ||F(x)|| on ``region`` (all of R^n when ``exact``).

    ``c`` is the constant the checks use: the certified bound when there is one, else the
    sampled estimate ``sampled`` (numerical evidence, an upper estimate of the true minimum)."""

    c: float
    exact: bool
    region: Box | None
    method: str
    certified: float | None = None   # rigorous lower bound on ``region`` (None: not available)
    sampled: float | None = None

    @property
    def rigorous(self) -> bool:
        return self.exact or self.certified is not None


def manifold_constant(ctx: SchemeContext, region: Box | None = None) -> ManifoldConstant:
    """c for ctx's model on ``region`` (default V), computed once per region and cached on ctx."""
    cache = ctx.facts.constants
    key = None if ctx.model.linear is not None else (region or ctx.region)
    if key not in cache:
        cache[key] = _manifold_constant(ctx, region)
    return cache[key]


def _manifold_constant(ctx: SchemeContext, region: Box | None) -> ManifoldConstant:
    model, M = ctx.model, manifold_of(ctx)
    if model.linear is not None:
        return _linear_constant(model)
    if ctx.manifold_is_everything():       # F = 0: dist = 0 everywhere, c dist <= ||F|| for every c; 0 by convention
        return ManifoldConstant(0.0, True, None, "F = 0, so M = R^n and dist(x, M) = 0: c = 0 (any c holds)")
    region = region or ctx.region
    rng = ctx.rng(NAME, "constant")
    count = C_SAMPLES if M.is_subspace else C_SAMPLES_NONLINEAR
    X = region.sample(count, rng)
    ratio = _ratio_function(ctx)
    values = ratio(X)
    order = np.argsort(values)[:5]
    best = float(values[order[0]]) if np.isfinite(values[order[0]]) else np.inf
    bounds = list(zip(region.lower, region.upper))
    for i in order:
        res = so.minimize(lambda x: ratio(x[None])[0], X[i], bounds=bounds, method="L-BFGS-B",
                          options={} if M.is_subspace else {"maxiter": CURVED_REFINEMENT_ITERATIONS})
        if res.success or np.isfinite(res.fun):
            best = min(best, float(res.fun))
    sampled = (f"min of ||F(x)||/dist(x, M) over {len(X)} samples of {region.describe()} refined by 5 L-BFGS-B "
               "local minimisations")
    certificate = certified_constant(model.manifold_map, M.normal, model.states, region) if M.is_subspace else None
    if certificate is None or certificate.c <= 0:
        return ManifoldConstant(best, False, region, sampled, None, best)
    return ManifoldConstant(certificate.c, False, region,
                            f"certified c = {certificate.c:.6g} on {region.describe()}: {certificate.method}; "
                            f"sampled cross-check c = {best:.6g} ({sampled})", certificate.c, best)


def _linear_constant(model) -> ManifoldConstant:
    """c = a rational lower bound of the smallest non-zero singular value of F's matrix, within
    1e-9 of it, certified exactly: ||F x||^2 >= c^2 dist(x, M)^2 for every x in R^n
    (:mod:`phverify.certify.linear_constant`). The scheme's step coordinates x = J_- w are used
    when it provides them (F J_- = R^{1/2} Q: sparse, small numbers), else x itself with F^T F."""
    L = model.linear
    if L.gram_agrees:        # then coordinates and coordinate_gram exist
        T, gram, where = L.coordinates, L.coordinate_gram, "x = J_- w (T = J_-, G_T = Q R Q)"
    else:
        T, gram, where = sp.eye(model.n), gram_of(model), "T = I (G_T = F^T F)"
    found = certified_linear_constant(T, gram, model.F_text, where)
    if found.c == 0 and found.kernel_dim < model.n:    # a linear F always has c > 0: none certified, not none
        return ManifoldConstant(0.0, False, None, found.method)
    return ManifoldConstant(float(found.c), True, None, found.method)


def _ratio_function(ctx: SchemeContext):
    F, M = ctx.compiled.F, manifold_of(ctx)

    def ratio(X: np.ndarray) -> np.ndarray:
        d = M.distance(X)
        f = np.linalg.norm(batch(F, X), axis=1)
        out = np.full(len(X), np.inf)
        far = d > MIN_DISTANCE
        out[far] = f[far] / d[far]
        return out
    return ratio


@dataclass(frozen=True)
class Smoothness:
    """Whether F is C^2: ``verdict`` is "everywhere", "on V", "refuted" (with a witness) or "unknown"."""

    verdict: str
    reason: str
    witness: dict | None = None


def is_c2(model, region: Box, seed: int = 0) -> Smoothness:
    """F is C^2 where it has no non-smooth functions, its radicands are positive and its
    denominators do not vanish (:mod:`phverify.certify.positivity`: sympy, sums of squares, intervals)."""
    if model.linear is not None:
        return Smoothness("everywhere", "F is linear")
    if model.implicit:
        return _implicit_smoothness(model, region, seed)
    F = model.manifold_map
    if any(F.has(f) for f in NON_SMOOTH):
        return Smoothness("unknown",
                          "F contains a function that may be non-smooth (Abs, sign, Piecewise, Min/Max, ...)")
    found = _signs_shown(F, "F", model.states, region, seed)
    if isinstance(found, Smoothness):
        return found
    on_region = found
    where = f"on V = {region.describe()}" if on_region else "on R^n"
    return Smoothness("on V" if on_region else "everywhere",
                      f"F is C^infinity {where}: polynomials and rational functions whose radicands are positive "
                      "and denominators non-zero (shown by sympy, exact sums of squares or interval arithmetic)")


def _signs_shown(expr: sp.Matrix, label: str, states, region: Box, seed: int) -> bool | Smoothness:
    """Radicands of ``expr`` positive and its denominators non-zero (phverify.certify.positivity):
    True when some sign holds on V only, False when all hold on R^n, else the failing Smoothness."""
    checks = [(p.base, False, "radicand") for p in expr.atoms(sp.Pow) if not p.exp.is_integer]
    checks += [(den, True, "denominator") for entry in expr
               for den in [sp.fraction(sp.factor(sp.together(entry)))[1]] if not den.is_number]
    on_region = False
    for e, nonzero, what in checks:
        found = positive(e, states, region, seed, nonzero_only=nonzero)
        if found.verdict == "refuted":
            return Smoothness("refuted", f"the {what} {e} of {label}: {found.reason}", found.witness)
        if not found.shown:
            return Smoothness("unknown", f"the {what} {e} of {label}: {found.reason}")
        on_region |= found.verdict == "on V"
    return on_region


def _implicit_smoothness(model, region: Box, seed: int) -> Smoothness:
    """F(x) = G(x) grad_bar H|_x^{a(x)}: the discrete gradient of a smooth H is smooth (its
    divided differences have removable singularities only), G(x) must be smooth (its
    radicands and denominators shown positive), and a(x) is as smooth as r by the implicit
    function theorem where d r / d a is invertible (Newton converged at the samples)."""
    found = _signs_shown(model.factor.G, "R^(1/2)", model.states, region, seed)
    if isinstance(found, Smoothness):
        return found
    return Smoothness("on V", "F(x) = R(x)^(1/2) grad_bar H|_x^(x^aut(x)) is C^2 on V: H and R^(1/2) are smooth, the "
                      "discrete gradient's divided differences have removable singularities only, and x^aut(x) is "
                      "smooth by the implicit function theorem (the implicit step was solved at the samples)")


def check(ctx: SchemeContext) -> Finding:
    model = ctx.model
    manifold_of(ctx)   # raises UnsupportedError when F is not available
    smooth = is_c2(model, ctx.region, ctx.int_seed(NAME, "smoothness"))
    c2, c2_reason = smooth.verdict in ("everywhere", "on V"), smooth.reason
    nonempty = True   # F(0) = R(0)^{1/2} Q J_-(0)^{-1} 0 = 0, so 0 is in M
    rank = ctx.facts.rank
    s = rank.kernel_dim if rank else None
    constant_s = rank is None or rank.constant
    estimate = manifold_constant(ctx)
    n = model.n
    details = {"C2": c2, "C2_reason": c2_reason, "nonempty": nonempty, "s": s, "n": n,
               "c": estimate.c, "c_exact": estimate.exact, "c_method": estimate.method,
               "c_certified": estimate.c if estimate.exact else estimate.certified, "c_sampled": estimate.sampled,
               "region": estimate.region.to_json() if estimate.region else "R^n"}
    problems, witnesses, undecided = [], [], []
    if smooth.verdict == "refuted":
        problems.append(c2_reason)
        witnesses.append(smooth.witness)
    elif not c2:
        undecided.append(c2_reason)
    outside = None
    if s is not None and not 0 < s < n:
        outside = (f"s = dim ker DF = {s} violates 0 < s < n = {n}"
                   + (" (R > 0 on the image: M = {0})" if s == 0 else " (F = 0: M = R^n)"))
    if not constant_s:
        assert rank is not None and rank.rank_range is not None   # what `not rank.constant` means
        undecided.append(f"dim ker DF is not constant near M (numerical ranks {list(rank.rank_range)})")
    if estimate.c <= 0 and s != n:
        (problems if estimate.exact else undecided).append(
            "no c > 0 exists for the estimate c dist(x, M) <= ||F(x)|| (exact)" if estimate.exact else
            "no c > 0 found for the estimate c dist(x, M) <= ||F(x)||")
    notes = _paper_comparison(ctx, s)
    details["witnesses"] = witnesses
    if outside and not problems:
        return Finding(NAME, Status.NOT_APPLICABLE,
                       f"{outside}: the case is outside the setting of Assumption 8 (which asks for 0 < s < n), "
                       "so Theorems 9 and 15 do not apply to it; this is not a counterexample to them",
                       details, notes=notes, expected_by="Assumption 8 (0 < s < n)")
    if outside:
        problems.append(outside)
    if problems:
        return Finding(NAME, Status.FAILED, "; ".join(problems), details, notes=notes)
    if undecided:
        return Finding(NAME, Status.INCONCLUSIVE, "; ".join(undecided), details, notes=notes)
    rank_proved = rank is not None and rank.proved
    proved = rank_proved and estimate.rigorous and smooth.verdict in ("everywhere", "on V")
    where = "" if estimate.exact and smooth.verdict == "everywhere" else f" on V = {ctx.region.describe()}"
    evidence = (f"(1) {c2_reason}; (2) 0 in M, s = {s} with 0 < s < n = {n}; (3) c = {estimate.c:.6g} "
                f"({estimate.method})" + (f"; proved{where}" if proved else ""))
    return Finding(NAME, Status.PROVED if proved else Status.PASSED, evidence, details,
                   [("c", f"{estimate.c:.6g}")], notes)


def _paper_comparison(ctx: SchemeContext, s) -> list[str]:
    claimed = ctx.claims.get("kernel_dim") if ctx.claims else None
    if claimed is None or s is None:
        return []
    if claimed == s:
        return [f"The paper states s = {claimed}, which agrees with dim ker DF = {s}."]
    return [f"The paper states s = {claimed}; the Assumption's own definition, s = dim ker DF(x), gives s = {s} "
            f"(the paper's value equals rank DF = codim M = {ctx.model.n - s}). Both satisfy 0 < s < n, so the "
            "conclusion of Theorem 9 is unaffected."]


SPEC = PropertySpec(NAME, GROUP, {None: "Assumption 8 (the manifold M)"},
                    check, requires=("manifold",), aliases=("assumption_1",))
