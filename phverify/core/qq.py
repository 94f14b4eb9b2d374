"""Exact arithmetic: turning user numbers into rationals and exact linear algebra over QQ.

Everything the verifier *proves* about constant matrices goes through this module:
sympy's ``DomainMatrix`` over the rationals keeps the arithmetic exact and fast.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from numbers import Number
from typing import Any, SupportsComplex, cast

import numpy as np
import sympy as sp
from sympy import default_sort_key
from sympy.polys.domains import EXRAW, QQ, ZZ
from sympy.polys.matrices import DomainMatrix

from phverify.core.cache import RUN_CACHE


def to_exact(value) -> sp.Expr:
    """Convert a number or sympy expression to an exact sympy object.

    Python floats become the rational they print as (``0.1 -> 1/10``), so a case
    written with decimals means what it says; sympy Floats inside expressions too.
    Strings are refused: parsing them would need ``eval``.
    """
    if isinstance(value, str):
        raise TypeError("a string")
    if isinstance(value, bool):
        raise TypeError("a bool")
    if isinstance(value, float):
        if not np.isfinite(value):
            raise TypeError(f"the non-finite number {value}")
        return sp.Rational(repr(float(value)))   # np.float64 is a float whose repr is 'np.float64(...)'
    if isinstance(value, (int, np.integer)):
        return sp.Integer(int(value))
    if isinstance(value, np.floating):
        return to_exact(float(value))
    if isinstance(value, Fraction):
        return sp.Rational(value.numerator, value.denominator)
    if isinstance(value, sp.Basic):
        expr = sp.sympify(value)
        floats = expr.atoms(sp.Float)
        if floats:
            expr = expr.xreplace({f: sp.Rational(str(f)) for f in floats})
        return expr
    if isinstance(value, Number):
        number = cast(SupportsComplex, value)   # every numbers.Number in practice: int, float, complex, numpy
        return to_exact(complex(number).real) if complex(number).imag == 0 else sp.sympify(value)
    raise TypeError(f"a {type(value).__name__}")


def is_rational_matrix(M: sp.Matrix) -> bool:
    """True when every entry is a rational number (no symbols, no radicals); read off the domain of
    the matrix's internal representation when it has one (QQ or ZZ), else entry by entry."""
    rep = getattr(M, "_rep", None)
    if isinstance(rep, DomainMatrix) and (rep.domain.is_QQ or rep.domain.is_ZZ):
        return True
    return all(entry.is_Rational for entry in M)


def qq(M: sp.Matrix) -> DomainMatrix:
    """The rational matrix M as a DomainMatrix over QQ (M must be rational).

    A sympy Matrix made by DomainMatrix arithmetic keeps its entries over QQ or ZZ internally
    (``_rep``); that representation is copied (milliseconds at n = 160) instead of converting every
    entry back from a sympy Rational (half a second)."""
    rep = getattr(M, "_rep", None)
    if isinstance(rep, DomainMatrix) and (rep.domain.is_QQ or rep.domain.is_ZZ) and rep.shape == M.shape:
        return rep.convert_to(QQ).copy()
    return DomainMatrix.from_Matrix(M).convert_to(QQ)


def inverse_det_qq(M: sp.Matrix) -> tuple[sp.Matrix, sp.Rational]:
    """M^{-1} and det M of a square invertible rational matrix, exactly: the inverse by
    fraction-free elimination (``inv_den``), the determinant by :func:`det_qq`."""
    det = det_qq(M)
    if det == 0:
        raise ZeroDivisionError("the matrix is singular")
    num, den = qq(M).inv_den()
    return (num.to_field() * (QQ.one / QQ.convert(den))).to_Matrix(), det


def content_key(M: sp.Matrix) -> tuple:
    """A hashable key of M's entries for the content memos: its non-zero entries read off the QQ / ZZ
    representation when it has one (the n = 1000 chain's Q: 3000 entries, not 10^6 sympy numbers)."""
    rep = getattr(M, "_rep", None)
    if isinstance(rep, DomainMatrix) and (rep.domain.is_QQ or rep.domain.is_ZZ) and rep.shape == M.shape:
        rows = rep.convert_to(QQ).to_sdm()
        return M.shape, tuple((i, tuple(sorted(rows[i].items()))) for i in sorted(rows))
    return M.shape, tuple(M)


def columns(vectors, rows: int) -> sp.Matrix:
    """The rows x k matrix whose columns are these k vectors, built at once (sympy's hstack joins them
    one at a time, quadratic in k: 18 s for the 500 normal vectors of the n = 1000 chain); from their
    non-zeros over QQ when every vector is rational."""
    if not vectors:
        return sp.zeros(rows, 0)
    if all(is_rational_matrix(v) for v in vectors):
        out: dict = {}
        for j, v in enumerate(vectors):
            for i, row in qq(v).to_sdm().items():
                for value in row.values():
                    out.setdefault(i, {})[j] = value
        return DomainMatrix(out, (rows, len(vectors)), QQ).to_Matrix()
    return sp.Matrix([list(v) for v in vectors]).T


def block_diagonal(A: sp.Matrix, m: int) -> sp.Matrix:
    """diag(A, 0_m) (sympy's diag takes seconds for a 1000 x 1000 block)."""
    return A.row_join(sp.zeros(A.rows, m)).col_join(sp.zeros(m, A.cols + m))


def entry_strings(v: sp.Matrix) -> list[str]:
    """str() of each entry of a rational matrix in row-major order, read off its QQ representation when
    it has one (500 vectors of 1000 entries: no sympy number made)."""
    rep = getattr(v, "_rep", None)
    if isinstance(rep, DomainMatrix) and (rep.domain.is_QQ or rep.domain.is_ZZ):
        if rep.domain.is_ZZ:
            return [str(int(e)) for e in rep.to_list_flat()]
        return [f"{int(e.numerator)}/{int(e.denominator)}" if int(e.denominator) != 1 else str(int(e.numerator))
                for e in rep.to_list_flat()]         # as sympy prints a Rational
    return [str(c) for c in v]


def solve_qq(A: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    """A^{-1} B exactly for a square invertible rational A (python-flint's Dixon p-adic solver when
    installed: the chain's J_- at n = 1000 with 50 right-hand sides in about 5 s; else sympy's LU).
    A zero B gives zero at once (the DDR's x = J_- w has no input part: X_u = 0)."""
    if B.cols == 0 or A.rows == 0 or B.is_zero_matrix:
        return sp.zeros(A.cols, B.cols)
    return qq(A).to_dense().lu_solve(qq(B).to_dense()).to_sparse().to_Matrix()


def _sparse_rows(M: sp.Matrix) -> dict:
    """Row i -> {j: M[i, j] != 0} with QQ elements (gmpy2's mpq when installed)."""
    rows: dict[int, dict[int, Any]] = {i: {} for i in range(M.rows)}
    for i, row in qq(M).to_sdm().items():
        rows[i] = dict(row)
    return rows


def det_qq(M: sp.Matrix) -> sp.Rational:
    """det M exactly, by Gaussian elimination over QQ on sparse rows (pivot: the candidate
    row with the fewest non-zeros, so banded matrices stay banded)."""
    n = M.rows
    if n != M.cols:
        raise ValueError("det_qq needs a square matrix")
    rows = _sparse_rows(M)
    det = QQ.one
    remaining = set(range(n))
    pivot_row = []
    for col in range(n):
        candidates = [i for i in remaining if col in rows[i]]
        if not candidates:
            return sp.Integer(0)
        p = min(candidates, key=lambda i: (len(rows[i]), i))
        remaining.discard(p)
        pivot_row.append(p)
        prow = rows[p]
        pivot = prow[col]
        det *= pivot
        for i in candidates:
            if i != p:
                sparse_axpy(rows[i], -(rows[i][col] / pivot), prow)
    return QQ.to_sympy(det) * _permutation_sign(pivot_row)


def sparse_axpy(row: dict, factor, other: dict) -> None:
    """row += factor * other on sparse rows, dropping exact zeros."""
    for j, v in other.items():
        new = row.get(j, QQ.zero) + factor * v
        if new:
            row[j] = new
        else:
            row.pop(j, None)


def _permutation_sign(perm: list) -> int:
    seen, sign = [False] * len(perm), 1
    for start in range(len(perm)):
        length, i = 0, start
        while not seen[i]:
            seen[i] = True
            i = perm[i]
            length += 1
        if length and length % 2 == 0:
            sign = -sign
    return sign


@dataclass(frozen=True)
class LDLResult:
    """Outcome of :func:`ldl_psd` for a symmetric rational n x n matrix M.

    ``pivots``: the positive pivots d_k of M = sum_k d_k l_k l_k^T found before the
    elimination stopped; ``psd``: M >= 0 (then ``rank`` = len(pivots) is its rank);
    ``witness``: when not psd, an exact rational v with v^T M v = ``value`` < 0."""

    psd: bool
    rank: int
    n: int
    pivots: tuple
    witness: sp.Matrix | None = None
    value: sp.Rational | None = None

    @property
    def positive_definite(self) -> bool:
        return self.psd and self.rank == self.n


def ldl_psd(M: sp.Matrix) -> LDLResult:
    """See :func:`_ldl_psd` (results cached by the matrix's entries)."""
    return RUN_CACHE.ldl.get(content_key(M), lambda: _ldl_psd(M))


def _ldl_psd(M: sp.Matrix) -> LDLResult:
    """Decide exactly whether the symmetric rational M is positive semidefinite, by one
    LDL^T elimination over QQ with symmetric (diagonal) pivoting.

    Each step picks a positive diagonal entry d = S[k, k] of the current Schur complement
    S (the one with the fewest off-diagonal non-zeros, to limit fill-in) and replaces S
    by S - s s^T / d restricted to the other indices (s = S[:, k]). M >= 0 iff every
    Schur complement is: the elimination stops when no diagonal entry is positive; then
    M >= 0 iff the remaining block is zero. A negative diagonal entry, or a zero
    diagonal pair with S[i, j] != 0, gives a direction of negative curvature of the
    block, lifted back through the eliminated steps to an exact witness v with
    v^T M v < 0 (checked by a separate exact evaluation). O(n^3) rational operations in
    the worst case, far fewer on sparse matrices."""
    n = M.rows
    if n != M.cols:
        raise ValueError("ldl_psd needs a square matrix")
    rows = _sparse_rows(M)
    for i in range(n):   # exact symmetry, so that working on rows is working on columns
        for j, v in rows[i].items():
            if rows[j].get(i) != v:
                raise ValueError(f"ldl_psd needs a symmetric matrix: M[{i},{j}] != M[{j},{i}]")
    active = set(range(n))
    steps, pivots = [], []
    while active:
        positive = [i for i in active if rows[i].get(i, QQ.zero) > 0]
        if not positive:
            break
        k = min(positive, key=lambda i: (len(rows[i]), i))
        active.discard(k)
        prow = rows.pop(k)
        d = prow.pop(k)
        s = {i: v for i, v in prow.items() if i in active}
        for i, si in s.items():     # rows[i] -= (s_i / d) s  (symmetric Schur complement)
            rows[i].pop(k, None)
            sparse_axpy(rows[i], -(si / d), s)
        for i in active:
            rows[i].pop(k, None)
        steps.append((k, d, s))
        pivots.append(QQ.to_sympy(d))
    w = _negative_direction_of_block(rows, active)
    if w is None:
        return LDLResult(True, len(pivots), n, tuple(pivots))
    for k, d, s in reversed(steps):   # lift: v_k = -(s^T w) / d keeps v^T S v = w^T S' w
        w[k] = -sum((v * w[i] for i, v in s.items() if i in w), QQ.zero) / d
    v = sp.Matrix([QQ.to_sympy(w.get(i, QQ.zero)) for i in range(n)])
    value = quadratic_value_qq(M, v)
    if not value < 0:   # cannot happen; refuse to claim anything rather than trust the lift
        raise ArithmeticError("LDL^T witness lift failed")
    return LDLResult(False, len(pivots), n, tuple(pivots), v, value)


def _negative_direction_of_block(rows: dict, active: set) -> dict | None:
    """A w (sparse, QQ) with w^T S w < 0 on the remaining block S (no positive diagonal),
    or None when S = 0 (then S is PSD)."""
    for i in sorted(active):
        if rows[i].get(i, QQ.zero) < 0:
            return {i: QQ.one}
    for i in sorted(active):
        for j, v in rows[i].items():
            if j in active and j != i and v:
                return {i: QQ.one, j: -QQ.one if v > 0 else QQ.one}   # S_ii = S_jj = 0: -2|S_ij|
    return None


def quadratic_value_qq(M: sp.Matrix, v: sp.Matrix) -> sp.Rational:
    """v^T M v exactly (rational M and v)."""
    V = qq(v)
    return QQ.to_sympy((V.transpose() * qq(M) * V).to_list_flat()[0])


def first_nonpositive_leading_minor(M: sp.Matrix) -> tuple[int, sp.Rational] | None:
    """(k, det M[:k, :k]) for the first leading principal minor of the symmetric rational M
    that is <= 0, or None when all are positive (Sylvester: M > 0). One elimination in the
    natural order: while the minors are positive, minor_k = d_1 ... d_k with the pivots d_i."""
    rows = _sparse_rows(M)
    minor = QQ.one
    for k in range(M.rows):
        d = rows[k].get(k, QQ.zero)
        if d <= 0:
            if d == 0:
                return k + 1, sp.Integer(0)
            return k + 1, QQ.to_sympy(minor * d)
        minor *= d
        prow = {j: v for j, v in rows[k].items() if j > k}
        for i, si in prow.items():
            sparse_axpy(rows[i], -(si / d), prow)
    return None


def charpoly_psd(M: sp.Matrix) -> tuple[bool, list]:
    """Decide exactly whether the symmetric rational matrix M is positive semidefinite.

    Kept for its callers; it now runs one exact LDL^T elimination (:func:`ldl_psd`)
    instead of the characteristic polynomial (O(n^3) instead of O(n^4) and far smaller
    numbers). Returns (is_psd, pivots): the positive LDL^T pivots d_k found. The old
    criterion (coefficients of det(tI + M)) is :func:`charpoly_coefficients_psd`."""
    result = ldl_psd(M)
    return result.psd, list(result.pivots)


def charpoly_coefficients_psd(M: sp.Matrix) -> tuple[bool, list]:
    """p(t) = det(t I + M) = prod (t + mu_i) over the real eigenvalues mu_i of M. All
    coefficients of p are >= 0 iff all mu_i >= 0: if some mu_i < 0, p has the
    positive root -mu_i, impossible for a monic polynomial with non-negative
    coefficients. Returns (is_psd, coefficients). Slow (O(n^4)); an independent check."""
    coeffs = qq(-M).charpoly()  # det(t I - (-M)) = det(t I + M)
    coeffs = [QQ.to_sympy(c) for c in coeffs]
    return all(c >= 0 for c in coeffs), coeffs


def zz(M: sp.Matrix) -> tuple[int, DomainMatrix]:
    """(d, Z) with M = Z / d, Z an integer DomainMatrix over ZZ (d the lcm of M's denominators).
    Integer arithmetic skips the gcd of every rational operation: products and eliminations
    over ZZ are 10-30x faster than over QQ for the matrices of the chain benchmark."""
    rep = getattr(M, "_rep", None)
    if isinstance(rep, DomainMatrix) and rep.domain.is_ZZ and rep.shape == M.shape:
        return 1, rep.copy()             # already integer: no entry converted to QQ and back
    den, Z = qq(M).clear_denoms()
    den = den.element if hasattr(den, "element") else den
    return int(den), Z.convert_to(ZZ)


def _flint_dense() -> bool:
    """Whether sympy's dense matrices run on python-flint (DFM): then a dense product over QQ in C
    is 3-4x faster than the fraction-free product over ZZ (mul_qq) (chain n = 80 and 160)."""
    try:
        return type(DomainMatrix([[QQ(1)]], (1, 1), QQ).to_dense().rep).__name__ == "DFM"
    except Exception:          # no python-flint: pure-Python dense matrices
        return False


FLINT_DENSE = _flint_dense()


def nullspace_qq(M: sp.Matrix) -> list[sp.Matrix]:
    """An exact rational basis of ker M, scaled to integer vectors with gcd 1: the canonical basis
    read off the reduced row echelon form (:func:`kernel_columns`)."""
    if M.cols == 0:
        return []
    if not is_rational_matrix(M):
        raise ValueError("nullspace_qq needs a rational matrix")
    return [_primitive_vector(v, M.cols) for v in kernel_columns(M)[1]]


def _primitive_ints(entries: dict) -> dict:
    """The non-zero QQ entries {i: v} scaled to coprime Python integers with a positive first one
    (what :func:`primitive` does, with no sympy arithmetic)."""
    scale = math.lcm(*(int(v.denominator) for v in entries.values()))
    ints = {i: int(v.numerator) * (scale // int(v.denominator)) for i, v in entries.items()}
    g = math.gcd(*ints.values())
    if ints[min(ints)] < 0:
        g = -g
    return {i: v // g for i, v in ints.items()}


def _primitive_vector(entries: dict, n: int) -> sp.Matrix:
    """The n x 1 vector with the given non-zero QQ entries, scaled by :func:`_primitive_ints`."""
    column = [0] * n
    for i, v in (_primitive_ints(entries).items() if entries else ()):
        column[i] = v
    return sp.Matrix(column)


def kernel_matrix_qq(M: sp.Matrix) -> sp.Matrix:
    """The basis of :func:`nullspace_qq` as the columns of one integer matrix, built at once (no sympy
    vector per column: the n = 1000 chain's 500 normal vectors)."""
    if not is_rational_matrix(M):
        raise ValueError("kernel_matrix_qq needs a rational matrix")
    basis = kernel_columns(M)[1] if M.cols else []
    return _primitive_matrix(enumerate(basis), (M.cols, len(basis)))


def _primitive_matrix(columns, shape: tuple[int, int]) -> sp.Matrix:
    """The integer matrix of the given shape whose column j is the sparse column {row: QQ value} of
    each (j, column) in ``columns``, scaled by :func:`_primitive_ints` (absent or empty columns: zero)."""
    rows: dict = {}
    for j, entries in columns:
        for i, v in (_primitive_ints(entries).items() if entries else ()):
            rows.setdefault(i, {})[j] = ZZ(v)
    return DomainMatrix(rows, shape, ZZ).to_Matrix()


def kernel_columns(M: sp.Matrix) -> tuple[list[int], list[dict]]:
    """The pivot columns of M's reduced row echelon form and the canonical kernel basis read off it
    (the same vectors as :func:`nullspace_qq`, before scaling to integers) as sparse columns
    {row: QQ value}: for each free column f, x_f = 1 and x_p = -R[i, f] at the i-th pivot p. No
    sympy number is made, so a sparse n = 1000 matrix costs what its elimination costs."""
    if M.rows == 0:
        return [], [{j: QQ.one} for j in range(M.cols)]
    rows = qq(M).to_sdm()
    echelon = echelon_pivots(rows, M.rows)
    if echelon is not None:     # M = diag(pivot values) RREF(M): divide each row by its pivot
        pivots = echelon
        rows = {i: {j: v / rows[i][p] for j, v in rows[i].items()} for i, p in enumerate(pivots)}
    else:
        R, found = qq(M).to_dense().rref()
        pivots, rows = list(found), R.to_sdm()
    free = [j for j in range(M.cols) if j not in set(pivots)]
    where = {f: i for i, f in enumerate(free)}
    basis: list[dict] = [{f: QQ.one} for f in free]
    for i, p in enumerate(pivots):
        for j, v in rows.get(i, {}).items():
            if j in where:
                basis[where[j]][p] = -v
    return pivots, basis


def _rref(Z: DomainMatrix) -> tuple[sp.Matrix, list[int]]:
    """The reduced row echelon form of the integer matrix Z over QQ (its non-zero rows, pivots 1) and
    the pivot columns; unique, so python-flint's elimination (fmpq_mat.rref, in C, 4x faster at
    n = 120) and sympy's fraction-free rref_den give the same matrix."""
    if FLINT_DENSE:
        import flint
        R, rank = flint.fmpq_mat(flint.fmpz_mat(Z.to_list())).rref()
        rows = [[sp.Rational(int(R[i, j].p), int(R[i, j].q)) for j in range(R.ncols())] for i in range(rank)]
        pivots = [next(j for j, v in enumerate(row) if v != 0) for row in rows]
        return (sp.Matrix(rows) if rows else sp.zeros(0, Z.shape[1])), pivots
    rref, den, pivots = Z.rref_den()
    rank = len(pivots)
    R = (rref.convert_to(QQ) * (QQ.one / QQ.convert(den))).to_Matrix()[:rank, :]
    return R, list(pivots)


def rowspace_qq(M: sp.Matrix) -> list[sp.Matrix]:
    """An exact rational basis of the row space of M (as integer column vectors): the non-zero
    rows of its reduced row echelon form, by fraction-free elimination over ZZ (each row first
    scaled to coprime integers, which leaves the RREF unchanged and keeps the integers small)."""
    if M.rows == 0 or M.cols == 0:
        return []
    if is_rational_matrix(M):
        basis = row_basis_qq(M)
        return [basis[i, :].T for i in range(basis.rows)]
    return [v.copy() for v in RUN_CACHE.row_spaces.get(content_key(M), lambda: _rowspace(M))]


def row_basis_qq(M: sp.Matrix) -> sp.Matrix:
    """The basis of :func:`rowspace_qq` as the rows of one matrix (0 x M.cols when M has rank 0), built
    at once from Python integers when M is rational."""
    if M.rows == 0 or M.cols == 0 or not is_rational_matrix(M):
        return columns(rowspace_qq(M), M.cols).T
    return RUN_CACHE.row_spaces.get(("rows",) + content_key(M), lambda: _row_basis(M)).copy()


def _row_basis(M: sp.Matrix) -> sp.Matrix:
    """The non-zero rows of M's RREF over QQ (python-flint's, in C, when installed), each scaled to
    coprime integers."""
    R, pivots = qq(M).to_dense().rref()
    rref = R.to_sdm()
    rows = {i: {j: ZZ(v) for j, v in _primitive_ints(dict(rref[i])).items()} for i in range(len(pivots))}
    return DomainMatrix(rows, (len(pivots), M.cols), ZZ).to_Matrix()


def _rowspace(M: sp.Matrix) -> list[sp.Matrix]:
    R, pivots = _rref(zz(M)[1])
    return [primitive(R.row(i).T) for i in range(len(pivots))]


def primitive_columns(M: sp.Matrix) -> sp.Matrix:
    """M (rational) with every non-zero column scaled as by :func:`primitive`, as one integer matrix
    built at once (no sympy arithmetic per entry: the n = 1000 chain's 500 zero-cost steady states)."""
    if not M.cols:
        return sp.zeros(M.rows, 0)
    by_column: dict = {}
    for i, row in qq(M).to_sdm().items():
        for j, v in row.items():
            by_column.setdefault(j, {})[i] = v
    return _primitive_matrix(by_column.items(), M.shape)


def primitive(v: sp.Matrix) -> sp.Matrix:
    """v (rational entries) scaled to coprime integers with a positive first non-zero entry."""
    denominators = [sp.Rational(c).q for c in v]   # exact: no float identification
    scale = sp.ilcm(1, *denominators)  # the leading 1: ilcm/igcd need two arguments (n = 1)
    w = v * scale
    g = sp.igcd(0, *[int(c) for c in w]) or 1
    w = w / g
    first = next((c for c in w if c != 0), 1)
    return -w if first < 0 else w


def rank_qq(M: sp.Matrix) -> int:
    """Exact rank of a rational matrix: its row count when every row has a column of its own
    (:func:`own_columns`: a basis made by :func:`row_basis_qq`, in scaled echelon form, or a kernel
    basis read as rows), else by fraction-free elimination over ZZ."""
    if not (M.rows and M.cols):
        return 0
    if own_columns(qq(M).to_sdm(), M.rows):
        return M.rows
    return zz(M)[1].rank()


def own_columns(rows: dict, count: int) -> bool:
    """Whether each of the ``count`` sparse rows has a column where it alone is non-zero: then those
    columns carry an invertible diagonal block, so the rows are independent (a kernel basis from
    :func:`kernel_matrix_qq`, read as rows, is the identity on its free columns)."""
    if len(rows) != count:
        return False
    seen: dict = {}
    for row in rows.values():
        for j in row:
            seen[j] = seen.get(j, 0) + 1
    return all(any(seen[j] == 1 for j in rows[i]) for i in range(count))


def echelon_pivots(rows: dict, count: int) -> list[int] | None:
    """The pivot columns when the ``count`` sparse rows {i: {j: v}} are a reduced row echelon form up
    to non-zero row scales (every row non-zero, leading columns increasing, no other row non-zero in
    a leading column), else None. Then the leading block is diagonal and invertible, so the rows are
    independent, and dividing each by its leading entry gives the RREF itself: a basis from
    :func:`row_basis_qq` needs no second elimination (n = 500: 26 s each for the rank and the kernel)."""
    if len(rows) != count or any(not rows.get(i) for i in range(count)):
        return None
    pivots = [min(rows[i]) for i in range(count)]
    if any(a >= b for a, b in zip(pivots, pivots[1:])):
        return None
    leading = set(pivots)
    for i in range(count):
        if sum(1 for j in rows[i] if j in leading) != 1:      # only its own leading column
            return None
    return pivots


SPARSE_SECONDS_PER_PRODUCT = 5e-7     # measured: one scalar product of a sparse (SDM) product over QQ
DENSE_SECONDS_PER_PRODUCT = 3e-10     # one of flint's dense product over QQ (a 1000^3 product: 0.3 s)
DENSE_SECONDS_PER_ENTRY = 1e-7        # converting one entry between the sparse and the dense form


def _sparse_is_cheaper(left: DomainMatrix, right: DomainMatrix) -> bool:
    """Whether the sparse product left * right costs less than the dense one, from the scalar products
    it takes (sum over k of the non-zeros of column k of left times those of row k of right) against
    the dense product and its conversions: the banded step matrices at n = 1000 multiply in
    milliseconds in sparse form, where the dense product and its conversions take a second."""
    (r, k), c = left.shape, right.shape[1]
    column_counts: dict[int, int] = {}
    for row in left.to_sdm().values():
        for j in row:
            column_counts[j] = column_counts.get(j, 0) + 1
    rows = right.to_sdm()
    products = sum(count * len(rows.get(j, ())) for j, count in column_counts.items())
    dense = DENSE_SECONDS_PER_PRODUCT * r * k * c + DENSE_SECONDS_PER_ENTRY * (r * k + k * c + r * c)
    return SPARSE_SECONDS_PER_PRODUCT * products < dense


def mul_qq(*matrices: sp.Matrix) -> sp.Matrix:
    """Exact product of rational matrices: each product in sparse form when that takes fewer operations
    (:func:`_sparse_is_cheaper`), else with python-flint dense over QQ in C (DFM); without it,
    denominators cleared, the product taken over ZZ, one exact division at the end (much faster
    than sympy's Matrix or QQ products)."""
    if FLINT_DENSE:
        product = qq(matrices[0])
        for M in matrices[1:]:
            factor = qq(M)       # a dense intermediate stays dense: counting its non-zeros costs a conversion
            if product.rep.fmt == "sparse" and _sparse_is_cheaper(product, factor):
                product = product.to_sparse() * factor.to_sparse()
            else:
                product = product.to_dense() * factor.to_dense()
        return product.to_sparse().to_Matrix()
    den, out = zz(matrices[0])
    for M in matrices[1:]:
        d, Z = zz(M)
        den *= d
        out = out * Z
    return (out.convert_to(QQ) * (QQ.one / QQ(den))).to_Matrix() if den != 1 else out.convert_to(QQ).to_Matrix()


def scaled_product_zz(*matrices: sp.Matrix) -> sp.Matrix:
    """c times the product of rational matrices for some rational c > 0 (each factor's denominators
    cleared), an integer matrix, multiplied in sparse form: what the non-zeros cost, with no integer
    factor converted to QQ. For what a positive scale does not change (whether it is zero, its kernel,
    its columns made primitive): the step coordinates' sparse maps D, X and their kernels' bases at
    n = 1000, where :func:`mul_qq` pays for every zero and every conversion."""
    product = zz(matrices[0])[1].to_sparse()
    for M in matrices[1:]:
        product = product * zz(M)[1].to_sparse()
    return product.to_Matrix()


def scaled_rows(scales, M: sp.Matrix) -> sp.Matrix:
    """diag(scales) * M, for factors like D^{1/2} whose entries are not rational (a rational M: only its
    non-zeros are multiplied)."""
    if not M.rows:
        return M
    if not is_rational_matrix(M):
        return sp.Matrix([[s * M[i, j] for j in range(M.cols)] for i, s in enumerate(scales)])
    rows = {i: {j: scales[i] * QQ.to_sympy(v) for j, v in row.items()}
            for i, row in qq(M).to_sdm().items() if scales[i] != 0}
    return DomainMatrix(rows, M.shape, EXRAW).to_Matrix()      # sparse: no dense list of zeros built


def _term(c, *factors) -> sp.Expr:
    """c * prod(factors) for a non-zero sympy number c and factors already in Mul's canonical order,
    built without Mul.flatten (the construction of the chain's forms was dominated by it)."""
    if c == 1:
        return factors[0] if len(factors) == 1 else sp.Mul._from_args(factors)
    return sp.Mul._from_args((c,) + factors)


def _canonical(variables) -> list:
    """The variables with their rank in Mul's canonical order of factors (sympy's _args_sortkey)."""
    from sympy.core.basic import _args_sortkey
    ranked = sorted(range(len(variables)), key=lambda i: _args_sortkey(variables[i]))
    rank = [0] * len(variables)
    for r, i in enumerate(ranked):
        rank[i] = r
    return rank


def _sum(terms: list) -> sp.Expr:
    """Add(*terms) for distinct monomials (no two alike, no number among them): Add's canonical
    order (its _addsort) without Add.flatten's collection of like terms."""
    from sympy.core.basic import _args_sortkey
    if not terms:
        return sp.Integer(0)
    if len(terms) == 1:
        return terms[0]
    return sp.Add._from_args(sorted(terms, key=_args_sortkey))


def _plain(variables) -> bool:
    return all(isinstance(v, sp.Symbol) and v.is_commutative for v in variables)


def linear_forms(M: sp.Matrix, variables) -> sp.Matrix:
    """The column M v as expressions, built term by term (no symbolic matrix product)."""
    v = list(variables)
    rows = M.tolist()
    if not (_plain(v) and all(c.is_Number for row in rows for c in row)):
        return sp.Matrix([sp.Add(*[c * s for c, s in zip(row, v) if c != 0]) for row in rows])
    if len(set(v)) != len(v):
        return sp.Matrix([sp.Add(*[c * s for c, s in zip(row, v) if c != 0]) for row in rows])
    return sp.Matrix([_sum([_term(c, s) for c, s in zip(row, v) if c != 0]) for row in rows])


def sstr_fast(expr: sp.Expr) -> str:
    """``sp.sstr(expr)``, the same string, in linear time for a linear form c_1 x_1 + ... with rational
    c_i and symbols x_i (the equations of a large subspace M; sympy's printer takes 0.1 s for 250
    terms): terms in sympy's order for distinct symbols (lex on the monomials, generators sorted by
    ``default_sort_key``: the symbols' own order), each printed as sympy prints c*x."""
    if not isinstance(expr, sp.Add):
        return sp.sstr(expr)
    pairs = [term.as_coeff_Mul() for term in expr.args]
    if not all(c.is_Rational and isinstance(v, sp.Symbol) for c, v in pairs) \
            or len({v.name for _, v in pairs}) != len(pairs):      # equal names, other assumptions
        return sp.sstr(expr)
    pairs.sort(key=lambda pair: default_sort_key(pair[1]))
    out = []
    for c, v in pairs:
        p, q, name = abs(int(c.p)), int(c.q), sp.sstr(v)
        text = (name if p == 1 else f"{p}*{name}") + (f"/{q}" if q != 1 else "")
        out.append(("- " if c < 0 else "+ ") + text)
    first = out[0]
    return ("-" + first[2:] if first.startswith("-") else first[2:]) + "".join(" " + t for t in out[1:])


def quadratic_form(W: sp.Matrix, variables) -> sp.Expr:
    """v^T W v as an expanded expression (W need not be symmetric: W_ij + W_ji per pair i < j)."""
    v = list(variables)
    rows = W.tolist()
    n = len(rows)
    if not (_plain(v) and len(set(v)) == n and all(c.is_Number for row in rows for c in row)):
        terms = [rows[i][j] * v[i] * v[j] for i in range(n) for j in range(n) if rows[i][j] != 0]
        return sp.Add(*terms)
    rank = _canonical(v)
    terms = []
    for i in range(n):
        if rows[i][i] != 0:
            terms.append(_term(rows[i][i], v[i] ** 2))
        for j in range(i + 1, n):
            c = rows[i][j] + rows[j][i]
            if c != 0:
                a, b = (v[i], v[j]) if rank[i] < rank[j] else (v[j], v[i])
                terms.append(_term(c, a, b))
    return _sum(terms)
