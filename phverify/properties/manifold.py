"""The conservative manifold M = {x : R(x)^{1/2} Q J_-(x)^{-1} x = 0} in closed form,
with the rank of the Jacobian DF on M (paper, Assumption 8(2), Proposition 4)."""
from __future__ import annotations

import numpy as np
import sympy as sp
from sympy.polys.domains import QQ

from phverify.core.cache import RUN_CACHE
from phverify.core.discrete import latex_matrix
from phverify.core.findings import Finding, Status
from phverify.core.qq import entry_strings, is_rational_matrix, qq, rank_qq
from phverify.numeric.geometry import exact_gram
from phverify.properties.spec import JacobianRank, PropertySpec, SchemeContext, manifold_of

NAME = "manifold"
GROUP = "manifold"
RANK_SAMPLES = 400
RANK_TOLERANCE = 1e-9


def gram_of(model) -> sp.Matrix:
    """exact_gram(model), computed once per model (the run cache): the manifold and Assumption 8
    checks share one product."""
    return RUN_CACHE.grams.get(model, exact_gram)


def dissipation_mismatch(model) -> str | None:
    """M is only the conservative manifold if F is the scheme's dissipation factor:
    d(x, 0) = h ||F(x)||^2 identically (both schemes, eqs. energy_balance_linear_DTpH and
    DT-pH_energybal). Returns a description of the mismatch, or None."""
    h = model.step
    if model.linear is not None and model.linear.step_agrees and model.linear.gram_agrees:
        # x = T w (v = (w, 0) at u = 0): d(x, 0) = w^T D_ww w and ||F x||^2 = w^T G_T w, both exactly
        L, n = model.linear, model.n
        D = qq(L.step.D[:n, :n])
        diff = ((D + D.transpose()) * QQ(1, 2) - qq(L.coordinate_gram) * QQ.from_sympy(h)).to_sdm()
        bad = sorted((i, j) for i, row in diff.items() for j, v in row.items() if v)
        return f"D_ww - h T^T F^T F T has the non-zero entry [{bad[0][0]},{bad[0][1]}] (step coordinates)" \
            if bad else None
    if model.linear is not None:
        L, n = model.linear, model.n
        gram = gram_of(model)
        Wxx = L.W[:n, :n]
        if is_rational_matrix(Wxx) and is_rational_matrix(gram):   # exact QQ comparison
            W = qq(Wxx)
            diff = ((W + W.transpose()) * QQ(1, 2) - qq(gram) * QQ.from_sympy(h)).to_sdm()
            bad = sorted((i, j) for i, row in diff.items() for j, v in row.items() if v)
        else:
            diff = (Wxx + Wxx.T) / 2 - h * gram
            bad = [(i, j) for i in range(n) for j in range(n) if sp.simplify(diff[i, j]) != 0]
        return f"W_xx - h F^T F has the non-zero entry [{bad[0][0]},{bad[0][1]}]" if bad else None
    zero_u = {u: 0 for u in model.inputs}
    residual = model.dissipation.xreplace(zero_u) - h * sum(f**2 for f in model.manifold_map)
    return None if sp.cancel(sp.together(residual)) == 0 else "d(x, 0) - h||F(x)||^2 does not vanish"


def check(ctx: SchemeContext) -> Finding:
    """The manifold finding; its rank facts are published as ``ctx.facts.rank`` for Assumption 8."""
    finding = (_implicit if ctx.model.implicit else _explicit)(ctx)
    d = finding.details
    rank_range = tuple(d["rank_range"]) if d.get("rank_range") else None
    ctx.facts.rank = JacobianRank(d.get("jacobian_rank"), d.get("kernel_dim"), rank_range,
                                             finding.status is Status.PROVED)
    return finding


def _explicit(ctx: SchemeContext) -> Finding:
    model, M = ctx.model, manifold_of(ctx)
    mismatch = dissipation_mismatch(model)
    if mismatch:
        return Finding(NAME, Status.FAILED, f"F is not the dissipation factor of this model ({mismatch}), so "
                       "{F = 0} is not where the scheme dissipates no energy",
                       {"equations": M.equation_strings(), "jacobian_rank": None, "kernel_dim": None})
    details = {"equations": M.equation_strings(), "subspace": M.is_subspace}
    F_shown = model.linear.F_latex(model.system.x) if model.linear is not None else \
        latex_matrix(model.manifold_map)
    formulas = [("F(x)", F_shown), ("\\mathcal{M}", M.latex() if len(M.equations) <= 8
                else rf"\text{{({len(M.equations)} linear equations, listed in the JSON)}}")]
    if model.linear is not None:
        rank = rank_qq(M.normal)
        details.update(jacobian_rank=rank, kernel_dim=model.n - rank, dimension=model.n - rank,
                       tangent_basis=[entry_strings(v) for v in M.tangent_basis], rank_method="exact")
        return Finding(NAME, Status.PROVED,
                       f"M = ker({model.F_text}) is a subspace of dimension {model.n - rank}; exact rational "
                       f"basis of its normal space: {M.equation_strings() or 'none (M = R^n)'}; DF = "
                       f"{model.F_text} has rank {rank}", details, formulas)
    ranks, points = jacobian_ranks(ctx)
    symbolic_rank = full_row_rank_on_subspace(model, M)
    rank_text = (f"DF has full row rank {symbolic_rank} at every point of M (a {symbolic_rank}-minor shown "
                 "non-zero by sympy), hence on a neighbourhood of M" if symbolic_rank is not None else
                 f"rank of DF by numerical SVD (tol {RANK_TOLERANCE:g}) at {len(points)} points on and near M")
    details.update(jacobian_rank=int(max(ranks)) if len(ranks) else None,
                   kernel_dim=int(model.n - max(ranks)) if len(ranks) else None,
                   rank_method=rank_text,
                   rank_range=[int(min(ranks)), int(max(ranks))] if len(ranks) else None,
                   dropped_factors=[sp.sstr(f) for f in M.dropped_factors])
    notes = []
    if M.dropped_factors:
        notes.append("Factors of F dropped because sympy shows them non-zero for every real x: "
                     + ", ".join(f"${sp.latex(f)}$" for f in M.dropped_factors) + ".")
    if M.undecided_factors:
        notes.append("Factors kept although their sign is undecided: "
                     + ", ".join(f"${sp.latex(f)}$" for f in M.undecided_factors) + ".")
    kind = "a subspace" if M.is_subspace else "a nonlinear manifold"
    exact = not M.undecided_factors and symbolic_rank is not None and symbolic_rank == details["jacobian_rank"]
    return Finding(NAME, Status.PROVED if exact else Status.PASSED,
                   f"M = {{{', '.join(e + ' = 0' for e in M.equation_strings())}}} ({kind}), obtained by factoring "
                   f"F symbolically and dropping factors that never vanish; {rank_text}", details, formulas, notes)


def full_row_rank_on_subspace(model, M) -> int | None:
    """r = rows of F if DF restricted to the subspace M has a non-vanishing r x r minor
    (decided by sympy on a parametrisation of M), else None. Full row rank on M is an
    open condition, so the rank is then r on a neighbourhood of M as well."""
    if not M.is_subspace or not M.tangent_basis:
        return None
    from itertools import combinations
    F = model.manifold_map
    r = F.rows
    params = sp.symbols(f"t1:{len(M.tangent_basis) + 1}", real=True)
    point = sum((t * v for t, v in zip(params, M.tangent_basis)), sp.zeros(model.n, 1))
    DF = F.jacobian(sp.Matrix(model.states)).xreplace(dict(zip(model.states, point)))
    for cols in combinations(range(model.n), r):
        minor = sp.factor(sp.cancel(DF.extract(list(range(r)), list(cols)).det()))
        num, den = sp.fraction(minor)
        if minor != 0 and all(f.is_number or sp.expand(f).is_positive or sp.expand(f).is_negative
                              for f in sp.Mul.make_args(num)):
            return r
    return None


def points_on_and_near(ctx: SchemeContext, count: int) -> np.ndarray:
    """Points of M inside the region V (projections of samples), and points at small
    normal offsets from them (a tubular neighbourhood)."""
    M = manifold_of(ctx)
    rng = ctx.rng(NAME, "rank samples")
    samples = ctx.region.sample(count, rng)
    on = M.project(samples)
    on = on[np.all(np.isfinite(on), axis=1)]
    offsets = rng.normal(scale=1e-3, size=on.shape)
    return np.vstack([on, on + offsets])


def jacobian_ranks(ctx: SchemeContext):
    model = ctx.model
    assert model.manifold_map is not None, "the caller has derived M, which needs F"
    DF = model.manifold_map.jacobian(sp.Matrix(model.states))
    f = sp.lambdify([model.states], DF, "numpy")
    points = points_on_and_near(ctx, RANK_SAMPLES // 2)
    ranks = []
    for p in points:
        s = np.linalg.svd(np.atleast_2d(np.array(f(p), dtype=float)), compute_uv=False)
        ranks.append(int(np.sum(s > RANK_TOLERANCE * max(1.0, s.max() if s.size else 1.0))))
    return np.array(ranks), points


def _implicit(ctx: SchemeContext) -> Finding:
    """Definition 5's DDR for a general H: F(x) = R(x)^{1/2} grad_bar H|_x^{x^aut(x)} with x^aut
    implicit. That F is the dissipation factor (d = h||F||^2 with G^T G = R) is shown
    symbolically in (x, a); M = {F = 0} is traced numerically (nearest points with a as
    auxiliary variables) and the rank of DF (implicit function theorem through CasADi's
    rootfinder) is taken by SVD at points on and near M."""
    import casadi as ca
    model, M = ctx.model, manifold_of(ctx)
    F = model.manifold_map
    assert F is not None, "manifold_of(ctx) raises when there is no F"
    mismatch = sp.cancel(sp.together(model.dissipation - model.step * sum(f**2 for f in F))) != 0
    details = {"equations": M.equation_strings(), "subspace": False, "implicit": True}
    if mismatch:
        return Finding(NAME, Status.FAILED, "d(x, a) - h||F(x, a)||^2 does not vanish: F is not the dissipation "
                       "factor of this model", dict(details, jacobian_rank=None, kernel_dim=None))
    x = ca.MX.sym("x", model.n)
    DF = ca.Function("DF", [x], [ca.jacobian(ctx.compiled.F(x), x)])
    points = points_on_and_near(ctx, RANK_SAMPLES // 4)
    sampled = []
    for p in points:
        J = np.atleast_2d(np.array(DF(p), dtype=float))
        sv = np.linalg.svd(J, compute_uv=False)
        sampled.append(int(np.sum(sv > RANK_TOLERANCE * max(1.0, sv.max() if sv.size else 1.0))))
    ranks = np.array(sampled)
    details.update(jacobian_rank=int(ranks.max()) if len(ranks) else None,
                   kernel_dim=int(model.n - ranks.max()) if len(ranks) else None,
                   rank_range=[int(ranks.min()), int(ranks.max())] if len(ranks) else None,
                   rank_method=f"numerical SVD (tol {RANK_TOLERANCE:g}) of DF at {len(points)} points on and near M")
    return Finding(NAME, Status.PASSED,
                   "F is the dissipation factor (d = h||F||^2, sympy); "
                   "M = {x : R(x)^(1/2) grad_bar H|_x^(x^aut(x)) = 0} "
                   f"traced numerically (no closed form in x alone); rank DF = {details['jacobian_rank']} at "
                   f"{len(points)} points on and near M", details,
                   [("F(x, a)", sp.latex(F)), ("\\mathcal{M}", M.latex())],
                   ["Definition 5's DDR with a non-quadratic H: the paper's Theorems 9 and 15 are proved for "
                    "quadratic H, so the findings below are numerical evidence."])


SPEC = PropertySpec(NAME, GROUP, {None: "the manifold M = {R^(1/2) Q J_-^(-1) x = 0}"},
                    check, requires=())
