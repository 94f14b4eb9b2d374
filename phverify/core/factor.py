"""The dissipation factor G with G^T G = R (the paper's R^{1/2}).

The dissipated energy uses R^{1/2} only through ||R^{1/2} v||^2 = v^T R v, and
ker G = ker R, so any factor gives the same manifold M and the same costs
(docs/design.md). Which factor was used is recorded for the report.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass

import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.matrices import DomainMatrix

from phverify.core.errors import UnsupportedError
from phverify.core.model import PHSystem
from phverify.core.qq import columns, is_rational_matrix, scaled_rows


@dataclass(frozen=True)
class DissipationFactor:
    """G (r x n) with G^T G = R; ``rational_rows`` spans the same row space with rational
    entries when R is constant (so kernels can be computed exactly)."""

    G: sp.Matrix
    description: str
    rational_rows: sp.Matrix | None = None
    row_scales: tuple | None = None   # G = diag(row_scales) * rational_rows when both are known


def dissipation_factor(system: PHSystem) -> DissipationFactor:
    R = system.R
    if system.R_sqrt is not None:
        G = system.R_sqrt
        rows = G if is_rational_matrix(G) else None
        return DissipationFactor(G, "the case's own factor R_sqrt (validated: R_sqrt^T R_sqrt = R)", rows,
                                 (1,) * G.rows if rows is not None else None)
    if is_rational_matrix(R):
        D, L = pivoted_ldl(R)
        rows = columns(L, R.cols).T
        G = scaled_rows([sp.sqrt(d) for d in D], rows) if D else sp.zeros(0, R.cols)
        return DissipationFactor(G, "G = D^{1/2} L^T from the exact pivoted LDL^T decomposition of R", rows,
                                 tuple(sp.sqrt(d) for d in D))
    if R.is_diagonal():
        rows = [i for i in range(R.rows) if sp.simplify(R[i, i]) != 0]
        G = sp.Matrix([[sp.sqrt(sp.factor(R[i, i])) if j == i else 0 for j in range(R.cols)] for i in rows])
        G = G.applyfunc(sp.expand) if rows else sp.zeros(0, R.cols)
        return DissipationFactor(G, "G = diag(sqrt(R_ii)) (R is diagonal; zero rows dropped)")
    raise UnsupportedError("R(x) is neither constant nor diagonal, so phverify cannot factor it symbolically",
                           "supply R_sqrt=G with G^T G = R in the PHSystem")


def pivoted_ldl(R: sp.Matrix) -> tuple[list, list]:
    """Exact R = sum_k d_k l_k l_k^T with d_k > 0 (R rational PSD), by symmetric pivoting on the largest
    diagonal entry (the first of equal ones) of the remaining Schur complement, S <- S - d l l^T with
    l = S[:, k] / d; over QQ on the sparse rows of R, so a sparse R costs what its fill-in costs."""
    from phverify.core.qq import qq
    n = R.rows
    S = {i: dict(row) for i, row in qq(R).to_sdm().items()}
    # the pivot is the top of a heap of (-diagonal, index), entries made stale by an update skipped
    pivots = [(-row[i], i) for i, row in S.items() if row.get(i, QQ.zero) > 0]
    heapq.heapify(pivots)
    D, L = [], []
    while pivots:
        negative, k = heapq.heappop(pivots)
        d = S.get(k, {}).get(k, QQ.zero)
        if d != -negative:       # stale: only positive diagonals are pushed, so a current entry has d > 0
            continue
        column = {i: row[k] / d for i, row in S.items() if row.get(k)}
        for i, li in column.items():
            row = S[i]
            for j, lj in column.items():
                value = row.get(j, QQ.zero) - d * li * lj
                if value:
                    row[j] = value
                else:
                    row.pop(j, None)
            if row.get(i, QQ.zero) > 0:
                heapq.heappush(pivots, (-row[i], i))
        D.append(QQ.to_sympy(d))
        L.append(DomainMatrix({i: {0: v} for i, v in column.items()}, (n, 1), QQ).to_Matrix())
    return D, L


def rational_rows_times(factor: DissipationFactor, M: sp.Matrix) -> sp.Matrix:
    """The factor's rational rows times M, exactly in QQ (the factor must have rational rows)."""
    from phverify.core.qq import mul_qq
    assert factor.rational_rows is not None, "only a factor with rational rows"
    return mul_qq(factor.rational_rows, M) if factor.rational_rows.rows else sp.zeros(0, M.cols)


def factor_times(factor: DissipationFactor, M: sp.Matrix) -> tuple[sp.Matrix, sp.Matrix | None]:
    """(G M, rational rows times M) with the rational part computed exactly in QQ."""
    from phverify.core.qq import scaled_rows
    if factor.rational_rows is None:
        return factor.G * M, None
    normal = rational_rows_times(factor, M)
    return scaled_rows(factor.row_scales, normal), normal
