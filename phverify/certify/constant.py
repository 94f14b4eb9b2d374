"""A certified constant c of Assumption 8 (3), c dist(x, M) <= ||F(x)|| on a box V,
when M = {N x = 0} is a subspace and F factors through it: F(x) = A(x) N x.

With Gamma = N N^T = C C^T (Cholesky) and y = N x = C w, dist(x, M)^2 = y^T Gamma^{-1} y
= ||w||^2 and ||F(x)|| = ||A(x) C w|| >= sigma_min(A(x) C) ||w||, so

    c = min_{x in V} sigma_min(A(x) C)

is valid. It is bounded from below rigorously by interval arithmetic with outward
rounding and branch-and-bound (:mod:`phverify.numeric.interval`); C is a floating-point
Cholesky factor of a constant rational matrix, whose relative error (~1e-16) is covered
by a safety factor of 1 - 1e-12 on the bound.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from phverify.core.region import Box
from phverify.numeric.interval import NotEnclosable, box_intervals, certified_minimum, compile_interval

SAFETY = 1 - 1e-12
TARGET_RATIO = 0.95       # stop refining when the certified bound is >= 95 % of the best point value
MAX_BOXES = 3000


@dataclass(frozen=True)
class CertifiedConstant:
    c: float                 # rigorous lower bound of min_V sigma_min(A(x) C)
    sampled_minimum: float   # the smallest value seen at a point (an upper bound of the minimum)
    boxes: int
    region: Box
    method: str


def factor_through_normal(F: sp.Matrix, normal: sp.Matrix, states) -> sp.Matrix | None:
    """A(x) with F(x) = A(x) N x exactly (checked by sympy), or None. Each component's
    polynomial part is divided by the linear forms N x (sympy.reduced); factors that are
    not polynomials stay in the coefficient."""
    forms = [sp.expand((normal.row(j) * sp.Matrix(states))[0, 0]) for j in range(normal.rows)]
    if not forms:
        return None
    rows = []
    for entry in F:
        if entry == 0:
            rows.append([sp.Integer(0)] * len(forms))
            continue
        num, den = sp.fraction(sp.factor(sp.together(entry)))
        poly, rest = sp.Integer(1), sp.Integer(1)
        for f in sp.Mul.make_args(num):
            if f.is_polynomial(*states):
                poly *= f
            else:
                rest *= f
        quotients, remainder = sp.reduced(sp.expand(poly), forms, *states)
        if sp.expand(remainder) != 0:
            return None
        rows.append([sp.factor(q * rest / den) for q in quotients])
    A = sp.Matrix(rows)
    residual = (A * sp.Matrix(forms) - F).applyfunc(lambda e: sp.cancel(sp.together(e)))
    return A if all(r == 0 for r in residual) else None


def certified_constant(F: sp.Matrix, normal: sp.Matrix, states, region: Box) -> CertifiedConstant | None:
    """The certified c on ``region``, or None when F does not factor or cannot be enclosed."""
    A = factor_through_normal(F, normal, states)
    if A is None:
        return None
    N = np.array(normal.evalf(), dtype=float)
    C = np.linalg.cholesky(N @ N.T)
    try:
        entries = [[compile_interval(A[i, j], states) for j in range(A.cols)] for i in range(A.rows)]
    except NotEnclosable:
        return None
    numeric = sp.lambdify([states], A, "numpy")
    k = C.shape[0]

    def value(x) -> float:
        AC = np.array(numeric(x), dtype=float).reshape(A.rows, A.cols) @ C
        return float(np.linalg.svd(AC, compute_uv=False)[-1]) if AC.size else 0.0

    def lower_bound(lo, hi) -> float:
        X = box_intervals(lo, hi)
        try:
            Ai = [[e(X) for e in row] for row in entries]
        except (ZeroDivisionError, ValueError):
            return 0.0
        AC = [[sum((Ai[i][l] * float(C[l, j]) for l in range(k)), 0) for j in range(k)] for i in range(len(Ai))]
        if k == 1:
            norm2 = sum((row[0] ** 2 for row in AC), 0)
            return float(np.sqrt(max(0.0, float(norm2.a))))
        return _sigma_min_lower(AC, k)

    result = certified_minimum(lower_bound, value, region, TARGET_RATIO, MAX_BOXES)
    c = max(0.0, result.lower * SAFETY)
    how = ("reached" if result.complete else f"not reached within {MAX_BOXES} boxes")
    method = (f"F(x) = A(x) N x with A = {sp.sstr(list(A))} (sympy, exact); c = min over V of sigma_min(A(x) C), "
              f"C C^T = N N^T, bounded below by interval arithmetic (mpmath iv, outward rounding) with "
              f"branch-and-bound over {result.boxes} boxes (target {TARGET_RATIO:.0%} of the best point value "
              f"{result.upper:.6g}: {how})")
    return CertifiedConstant(c, result.upper, result.boxes, region, method)


def _sigma_min_lower(AC, k: int) -> float:
    """sqrt of a lower bound of lambda_min(G), G = (AC)^T (AC) an interval matrix:
    lambda_min(G) >= lambda_min(mid G) - ||rad G||_F (Weyl), minus LAPACK's error bound."""
    G = [[sum((AC[i][a] * AC[i][b] for i in range(len(AC))), 0) for b in range(k)] for a in range(k)]
    mid = np.array([[(float(g.a) + float(g.b)) / 2 for g in row] for row in G])
    rad = np.array([[(float(g.b) - float(g.a)) / 2 for g in row] for row in G])
    low = np.linalg.eigvalsh(mid)[0] - np.linalg.norm(rad) - 1e-13 * k * np.linalg.norm(mid)
    return float(np.sqrt(max(0.0, low)))
