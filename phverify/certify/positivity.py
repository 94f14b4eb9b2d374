"""Deciding that an expression p(x) is positive (radicands, denominators of F), with more
than sympy's ``is_positive`` and without false alarms:

1. sympy's assumptions on the expanded and the factored form;
2. a polynomial of degree 2: p(x) = (1, x)^T G (1, x) with G > 0 exactly (LDL^T in QQ)
   proves p > 0 on R^n (completing the squares);
3. an even-degree polynomial whose factors are each shown positive by 1 or 2;
4. interval arithmetic with branch-and-bound on the region V: p > 0 on V.

If none applies, a sampled search looks for a witness: a point with p < 0, or two points
with opposite signs of p (so p vanishes between them). Only a witness makes the answer
``refuted``; otherwise it is ``unknown`` (the caller says inconclusive, never failed).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from phverify.core.region import Box
from phverify.numeric.interval import NotEnclosable, box_intervals, certified_minimum, compile_interval

SAMPLES = 2000


@dataclass(frozen=True)
class Positivity:
    verdict: str              # "everywhere", "on V", "refuted", "unknown"
    reason: str
    witness: dict | None = None

    @property
    def shown(self) -> bool:
        return self.verdict in ("everywhere", "on V")


def positive(expr: sp.Expr, states, region: Box, seed: int = 0, nonzero_only: bool = False) -> Positivity:
    """Is ``expr`` > 0 (or, with ``nonzero_only``, != 0) for every real x (or x in V)?"""
    e = sp.expand(expr)
    if e.is_positive or (nonzero_only and e.is_negative) or (e.is_number and (e > 0 or nonzero_only and e != 0)):
        return Positivity("everywhere", f"{expr} is {'positive' if not e.is_negative else 'negative'} (sympy)")
    for sign in ((1, -1) if nonzero_only else (1,)):
        if _polynomial_positive(sign * e, states):
            return Positivity("everywhere", f"{expr} = a sum of squares plus a positive constant "
                              "(exact: its Gram matrix G in (1, x) is PSD and no (1, x) lies in ker G)"
                              f"{' after a sign change' if sign < 0 else ''}")
    shown = _interval_positive(e, states, region, nonzero_only)
    if shown:
        return Positivity("on V", shown)
    witness = _witness(e, states, region, seed, nonzero_only)
    if witness:
        return Positivity("refuted", witness["text"], witness)
    return Positivity("unknown", f"the sign of {expr} could not be shown (sympy, sums of squares, intervals on V)")


def _polynomial_positive(p: sp.Expr, states) -> bool:
    if not p.is_polynomial(*states):
        return False
    constant, parts = sp.factor_list(p, *states)
    if constant == 0:
        return False
    sign = 1 if constant > 0 else -1
    for f, k in parts:
        if k % 2 == 0:
            if not _quadratic_positive(f, states) and not _quadratic_positive(-f, states):
                return False     # an even power of a factor that may vanish
            continue
        if _quadratic_positive(f, states):
            continue
        if _quadratic_positive(-f, states):
            sign = -sign
            continue
        return False
    return sign > 0


def _quadratic_positive(p: sp.Expr, states) -> bool:
    """p of total degree <= 2 written as (1, x)^T G (1, x): p > 0 on R^n when G >= 0 (exact)
    and no kernel vector of G has a non-zero first entry (p(x) = 0 iff (1, x) in ker G)."""
    from phverify.core.qq import charpoly_psd, nullspace_qq
    poly = sp.Poly(p, *states)
    if poly.total_degree() > 2:
        return False
    n = len(states)
    G = sp.zeros(n + 1, n + 1)
    G[0, 0] = poly.coeff_monomial(1)
    for i, s in enumerate(states):
        G[0, i + 1] = G[i + 1, 0] = poly.coeff_monomial(s) / 2
        for j, t in enumerate(states):
            coeff = poly.coeff_monomial(s * t)
            G[i + 1, j + 1] = coeff if i == j else coeff / 2
    if not all(v.is_Rational for v in G) or not charpoly_psd(G)[0]:
        return False
    return all(v[0] == 0 for v in nullspace_qq(G))


def _interval_positive(e: sp.Expr, states, region: Box, nonzero_only: bool) -> str | None:
    try:
        enclose = compile_interval(e, states)
    except NotEnclosable:
        return None
    numeric = sp.lambdify([states], e, "numpy")
    centre = (np.asarray(region.lower) + np.asarray(region.upper)) / 2
    sign = 1.0 if float(numeric(centre)) > 0 else -1.0
    if sign < 0 and not nonzero_only:
        return None

    def lower(lo, hi):
        try:
            v = enclose(box_intervals(lo, hi))
        except (ZeroDivisionError, ValueError):
            return -np.inf
        return float(v.a) if sign > 0 else -float(v.b)

    result = certified_minimum(lower, lambda x: sign * float(numeric(x)), region, ratio=0.0, max_boxes=2000)
    if result.lower > 0:
        return (f"{'positive' if sign > 0 else 'negative'} on V = {region.describe()}: interval arithmetic "
                f"(outward rounding) with branch-and-bound over {result.boxes} boxes, |value| >= {result.lower:.3g}")
    return None


def _witness(e: sp.Expr, states, region: Box, seed: int, nonzero_only: bool) -> dict | None:
    numeric = sp.lambdify([states], e, "numpy")
    X = region.sample(SAMPLES, np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,))))
    values = np.array([float(numeric(x)) for x in X])
    finite = np.isfinite(values)
    if not nonzero_only and np.any(finite & (values < 0)):
        i = int(np.argmin(np.where(finite, values, np.inf)))
        return {"x": X[i].tolist(), "value": float(values[i]),
                "text": f"{e} = {values[i]:.6g} < 0 at x = {X[i].tolist()}"}
    pos, neg = np.where(finite & (values > 0))[0], np.where(finite & (values < 0))[0]
    if len(pos) and len(neg):
        a, b = X[pos[0]], X[neg[0]]
        return {"x": a.tolist(), "y": b.tolist(), "value": [float(values[pos[0]]), float(values[neg[0]])],
                "text": f"{e} changes sign between x = {a.tolist()} and y = {b.tolist()}, so it vanishes between them"}
    return None
