"""Assumption 8 of the paper for F(x) = R(x)^{1/2} Q J_-(x)^{-1} x:

1) F is C^2;  2) M != {} and dim ker DF(x) = s on a neighbourhood of M with 0 < s < n;
3) the estimate c dist(x, M) <= ||F(x)|| on a region V (Lemma 5 of Karsai et al.).

For linear F the estimate holds on all of R^n with c the smallest non-zero singular
value of F's matrix; for nonlinear F, c is estimated from below on V by vectorised
sampling plus local minimisation (numerical evidence).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize as so
import sympy as sp

from ..exact import charpoly_psd, mul_qq, qq
from ..findings import Finding, Status
from ..manifold import exact_gram
from ..numeric import batch
from ..region import Box
from .base import SchemeContext, manifold_of

NAME = "assumption_1"
GROUP = "manifold"
C_SAMPLES = 20000          # samples of V for c when M is a subspace (cheap distances)
C_SAMPLES_NONLINEAR = 400  # samples when dist needs a nearest-point solve
MIN_DISTANCE = 1e-6        # points closer to M are left out of the ratio ||F|| / dist
NON_SMOOTH = (sp.Abs, sp.sign, sp.Piecewise, sp.Min, sp.Max, sp.floor, sp.ceiling, sp.Heaviside)


@dataclass(frozen=True)
class ManifoldConstant:
    """c with c dist(x, M) <= ||F(x)|| on ``region`` (all of R^n when ``exact``)."""

    c: float
    exact: bool
    region: Box | None
    method: str


def manifold_constant(ctx: SchemeContext, region: Box | None = None) -> ManifoldConstant:
    """c for ctx's model on ``region`` (default V), computed once per region and cached on ctx."""
    cache = ctx.__dict__.setdefault("_manifold_constants", {})
    key = None if ctx.model.linear is not None else (region or ctx.region)
    if key not in cache:
        cache[key] = _manifold_constant(ctx, region)
    return cache[key]


def _manifold_constant(ctx: SchemeContext, region: Box | None) -> ManifoldConstant:
    model, M = ctx.model, manifold_of(ctx)
    if model.linear is not None:
        return _linear_constant(model, M)
    region = region or ctx.region
    rng = np.random.default_rng(ctx.seed + 1)
    count = C_SAMPLES if M.is_subspace else C_SAMPLES_NONLINEAR
    X = region.sample(count, rng)
    ratio = _ratio_function(ctx)
    values = ratio(X)
    order = np.argsort(values)[:5]
    best = float(values[order[0]]) if np.isfinite(values[order[0]]) else np.inf
    bounds = list(zip(region.lower, region.upper))
    for i in order:
        res = so.minimize(lambda x: ratio(x[None])[0], X[i], bounds=bounds, method="L-BFGS-B")
        if res.success or np.isfinite(res.fun):
            best = min(best, float(res.fun))
    return ManifoldConstant(best, False, region, f"min of ||F(x)||/dist(x, M) over {len(X)} samples of "
                            f"{region.describe()} refined by 5 L-BFGS-B local minimisations")


def _linear_constant(model, M) -> ManifoldConstant:
    """c = a rational lower bound of the smallest non-zero singular value of F's matrix,
    certified exactly: F^T F - c^2 P >= 0 with P the orthogonal projector onto the normal
    space of M, i.e. ||F x||^2 >= c^2 dist(x, M)^2 for every x in R^n."""
    gram = exact_gram(model)
    N = M.normal
    if N.rows == 0:
        return ManifoldConstant(0.0, True, None, "F = 0, M = R^n: dist(x, M) = 0 for every x")
    values = np.linalg.eigvalsh(np.array(gram.evalf(), dtype=float))
    positive = values[values > 1e-12 * max(1.0, values.max())]
    estimate = float(np.sqrt(positive.min()))
    P = mul_qq(N.T, qq(mul_qq(N, N.T)).inv().to_Matrix(), N)
    for shrink in (1e-9, 1e-6, 1e-3, 1e-1):
        c = sp.Rational(int(estimate * (1 - shrink) * 10**12), 10**12)
        if c > 0 and charpoly_psd(gram - c**2 * P)[0]:
            return ManifoldConstant(float(c), True, None,
                                    f"c = {c} <= smallest non-zero singular value of R^(1/2) Q J_-^(-1); "
                                    "F^T F - c^2 P_normal >= 0 verified in exact arithmetic (holds on R^n)")
    return ManifoldConstant(0.0, True, None, "no rational c > 0 could be certified")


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


def is_c2(model) -> tuple[bool, str]:
    """F is C^2 on R^n if it has no non-smooth functions, its radicands are positive and
    its denominators never vanish (all shown by sympy)."""
    if model.linear is not None:
        return True, "F is linear"
    F = model.manifold_map
    if any(F.has(f) for f in NON_SMOOTH):
        return False, "F contains a non-smooth function (Abs, sign, Piecewise, Min/Max, ...)"
    for p in F.atoms(sp.Pow):
        if not p.exp.is_integer and not sp.expand(p.base).is_positive:
            return False, f"the radicand {p.base} of F is not shown positive"
    for entry in F:
        _, den = sp.fraction(sp.factor(sp.together(entry)))
        if not (den.is_number or sp.expand(den).is_positive or sp.factor(den).is_positive):
            return False, f"the denominator {den} of F is not shown non-zero"
    return True, "F is a composition of polynomials, positive radicands and denominators shown positive (C^infinity)"


def check(ctx: SchemeContext) -> Finding:
    model = ctx.model
    manifold_of(ctx)   # raises UnsupportedError when F is not available
    manifold = ctx.findings.get("manifold")
    c2, c2_reason = is_c2(model)
    nonempty = True   # F(0) = R(0)^{1/2} Q J_-(0)^{-1} 0 = 0, so 0 is in M
    s = manifold.details.get("kernel_dim") if manifold else None
    ranks = manifold.details.get("rank_range") if manifold else None
    constant_s = ranks is None or ranks[0] == ranks[1]
    estimate = manifold_constant(ctx)
    n = model.n
    details = {"C2": c2, "C2_reason": c2_reason, "nonempty": nonempty, "s": s, "n": n,
               "c": estimate.c, "c_exact": estimate.exact, "c_method": estimate.method,
               "region": estimate.region.to_json() if estimate.region else "R^n"}
    problems = []
    if not c2:
        problems.append(c2_reason)
    if s is not None and not 0 < s < n:
        problems.append(f"s = dim ker DF = {s} violates 0 < s < n = {n}"
                        + (" (R > 0 on the image: M = {0})" if s == 0 else " (F = 0: M = R^n)"))
    if not constant_s:
        problems.append(f"dim ker DF is not constant near M (ranks {manifold.details['rank_range']})")
    if estimate.c <= 0 and s != n:
        problems.append("no c > 0 found for the estimate c dist(x, M) <= ||F(x)||")
    notes = _paper_comparison(ctx, s)
    if problems:
        return Finding(NAME, Status.FAILED, "; ".join(problems), details, notes=notes)
    exact = estimate.exact and model.linear is not None
    evidence = (f"(1) {c2_reason}; (2) 0 in M, s = {s} with 0 < s < n = {n}; (3) c = {estimate.c:.6g} "
                f"({estimate.method})")
    return Finding(NAME, Status.PROVED if exact else Status.PASSED, evidence, details,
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
