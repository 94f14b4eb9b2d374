"""Assumption 8's constant for a linear F, certified exactly without an inverse.

For linear F(x) = F x with M = ker F, the estimate c dist(x, M) <= ||F x|| holds on all of R^n
for every c up to the smallest non-zero singular value of F. The certificate works in coordinates
x = T w (T invertible) in which F T is sparse: for the DDR and the midpoint rule T = J_- and
F T = R^{1/2} Q, so G_T = T^T F^T F T = Q R Q, while F = R^{1/2} Q J_-^{-1} itself is dense with
det J_- in every denominator. Then M = T K, K a basis of ker G_T, and for a rational c > 0

    ||F x||^2 >= c^2 dist(x, M)^2  for all x   <=>   S = G_T - c^2 T^T P T >= 0,

P the orthogonal projector onto M's normal space. S is the Schur complement of the (n + k)-square
block matrix

    Z = [[G_T / c^2 - T^T T,   T^T T K  ],
         [K^T T^T T,          -K^T T^T T K]]      (k = dim M)

(times c^2), whose lower right block is negative definite (T K has full column rank). By
Haynsworth's inertia additivity In(Z) = In(-K^T T^T T K) + In(S), so S >= 0 iff Z has exactly k
negative eigenvalues: one exact sparse symmetric elimination (:mod:`phverify.core.inertia`) on
matrices as sparse as T and G_T, no dense n x n rational matrix anywhere. The rational c tried
is the floating-point estimate (the generalised eigenvalues of (G_T, T^T T): those of F^T F)
shrunk by a relative 1e-9 first, so the certified c is within 1e-9 of the true constant when the
first attempt holds.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.matrices import DomainMatrix

from phverify.core.inertia import inertia
from phverify.core.qq import kernel_columns, qq
from phverify.numeric.compile import _np as exact_floats

SHRINKS = (1e-9, 1e-6, 1e-3, 1e-1)   # relative margins below the float estimate, tried in turn
DIGITS = 12                          # c is the estimate truncated to this many decimal places
HALVINGS = 60                        # after SHRINKS, c halved this many times at most (holds is monotone)


@dataclass(frozen=True)
class LinearConstant:
    """The certified c (0 when none could be certified), the float estimate it was shrunk from,
    k = dim M, and how it was established."""

    c: sp.Rational
    estimate: float
    kernel_dim: int
    method: str


def certified_linear_constant(T: sp.Matrix, gram: sp.Matrix, F_text: str = "F",
                              coordinates: str = "x = T w") -> LinearConstant:
    """c with ||F x|| >= c dist(x, ker F) on R^n, from an invertible rational T and the exact
    rational G_T = T^T F^T F T (module docstring); ``F_text`` and ``coordinates`` name F and T in
    the evidence."""
    n = T.rows
    pivots, kernel = kernel_columns(gram)
    k = len(kernel)
    if k == n:
        return LinearConstant(sp.Integer(0), 0.0, k, "F = 0, M = R^n: dist(x, M) = 0 for every x")
    estimate = _estimate(T, gram, pivots, kernel)
    blocks = _blocks(T, gram, pivots, kernel)
    tried = [sp.Rational(int(estimate * (1 - shrink) * 10**DIGITS), 10**DIGITS) for shrink in SHRINKS]
    tried = [c for c in tried if c > 0] or [sp.Integer(1)]
    while len(tried) < len(SHRINKS) + HALVINGS:   # holds is monotone in c: halve until it holds
        tried.append(tried[-1] / 2)
    for c in tried:
        if holds(blocks, c):
            return LinearConstant(c, estimate, k, (
                f"c = {c} <= smallest non-zero singular value of {F_text}; with {coordinates}, "
                f"M = T ker(G_T) (G_T = T^T F^T F T, dim M = {k}), the block matrix "
                "[[C^T G_T C/c^2 - C^T T^T T C, C^T T^T T K], [K^T T^T T C, -K^T T^T T K]] (K a basis of "
                "ker G_T, C its coordinate complement) has exactly dim M negative eigenvalues (exact sparse "
                "LDL^T inertia over QQ), so by Haynsworth's inertia formula ||F x||^2 - c^2 dist(x, M)^2 >= 0 "
                "(holds on R^n)"))
    return LinearConstant(sp.Integer(0), estimate, k, f"no rational c > 0 could be certified (tried {len(tried)} "
                          "values down to " + f"{float(tried[-1]):.3g})")


def _estimate(T: sp.Matrix, gram: sp.Matrix, pivots: list, kernel: list) -> float:
    """The smallest non-zero singular value of F in floating point, from the pencil restricted to the
    complement C of K = ker G_T: c^2 = min over y of y^T C^T G_T C y / dist(T C y, M)^2, the smallest
    eigenvalue of (C^T G_T C, (T C)^T P (T C)), P = I - U U^T with U an orthonormal basis of M = T K.
    Both are positive definite there, so the zeros of ker F (whose rounding would otherwise stand in
    for a tiny sigma_min^2) do not enter, and 1/c^2 is computed as the largest eigenvalue of the
    inverted pencil, which keeps its relative accuracy when sigma_min / sigma_max is tiny."""
    Tf, Gf = exact_floats(T), exact_floats(gram)
    n = T.rows
    Kf = np.zeros((n, len(kernel)))
    for col, vector in enumerate(kernel):
        for i, v in vector.items():
            Kf[i, col] = float(v)
    TC = Tf[:, pivots]
    if len(kernel):
        U, _ = np.linalg.qr(Tf @ Kf)
        TC = TC - U @ (U.T @ TC)
    G, D = Gf[np.ix_(pivots, pivots)], TC.T @ TC
    if not len(pivots):
        return 0.0
    try:      # 1/c^2 is the largest eigenvalue of (D, G): an extreme one, accurate relative to itself
        values = scipy.linalg.eigh(D, G, eigvals_only=True)
        return float(1 / np.sqrt(values.max())) if values.max() > 0 else 0.0
    except (np.linalg.LinAlgError, ValueError):          # G not numerically positive definite
        try:
            values = scipy.linalg.eigh(G, D, eigvals_only=True)
        except (np.linalg.LinAlgError, ValueError):
            return 0.0
        return float(np.sqrt(max(values.min(), 0.0)))


@dataclass(frozen=True)
class _Blocks:
    """The exact sparse blocks of Z: C^T G_T C, C^T T^T T C, C^T T^T T K and K^T T^T T K
    (C = the coordinate vectors of the pivot columns of G_T's echelon form, a complement of
    K = ker G_T: S K = 0, so S >= 0 iff C^T S C >= 0, and C^T S C > 0 when c is below the
    true constant, so Z has no zero eigenvalue then)."""

    gram: dict
    TT: dict
    TTK: dict
    KTTK: dict
    size: int     # n - k
    k: int


def _blocks(T: sp.Matrix, gram: sp.Matrix, pivots: list, kernel: list) -> _Blocks:
    n, k = T.rows, len(kernel)
    Tq = qq(T).to_sparse()
    TT = (Tq.transpose() * Tq).to_sdm()
    place = {p: i for i, p in enumerate(pivots)}          # C^T: keep the pivot coordinates, renumbered
    K = DomainMatrix({i: {} for i in range(n)}, (n, k), QQ).to_sdm()
    for col, vector in enumerate(kernel):
        for i, v in vector.items():
            K.setdefault(i, {})[col] = v
    Kd = DomainMatrix.from_rep(K) if k else None
    TTK = (DomainMatrix.from_rep(TT) * Kd).to_sdm() if Kd is not None else {}
    KTTK = (Kd.transpose() * DomainMatrix.from_rep(TTK)).to_sdm() if Kd is not None else {}
    G = qq(gram).to_sdm()
    return _Blocks(_restrict(G, place, place), _restrict(TT, place, place), _restrict(TTK, place, None),
                   {i: dict(row) for i, row in KTTK.items()}, len(pivots), k)


def _restrict(rows, keep_rows: dict, keep_cols: dict | None) -> dict:
    return {keep_rows[i]: {(keep_cols[j] if keep_cols is not None else j): v for j, v in row.items()
                           if keep_cols is None or j in keep_cols}
            for i, row in rows.items() if i in keep_rows}


def holds(blocks: _Blocks, c: sp.Rational) -> bool:
    """Whether ||F x||^2 >= c^2 dist(x, M)^2 on R^n: Z has exactly k = dim M negative eigenvalues."""
    size, k, inv_c2 = blocks.size, blocks.k, QQ.one / QQ.from_sympy(c**2)
    rows: dict[int, dict] = {i: {} for i in range(size + k)}
    for i, row in blocks.gram.items():
        for j, v in row.items():
            rows[i][j] = v * inv_c2
    for i, row in blocks.TT.items():
        for j, v in row.items():
            value = rows[i].get(j, QQ.zero) - v
            if value:
                rows[i][j] = value
            else:
                rows[i].pop(j, None)
    for i, row in blocks.TTK.items():
        for j, v in row.items():
            rows[i][size + j] = v
            rows[size + j][i] = v
    for i, row in blocks.KTTK.items():
        for j, v in row.items():
            rows[size + i][size + j] = -v
    return inertia(rows, size + k).negative == k
