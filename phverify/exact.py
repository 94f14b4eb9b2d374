"""Exact arithmetic: turning user numbers into rationals and exact linear algebra over QQ.

Everything the verifier *proves* about constant matrices goes through this module:
sympy's ``DomainMatrix`` over the rationals keeps the arithmetic exact and fast.
"""
from __future__ import annotations

from fractions import Fraction
from numbers import Number

import numpy as np
import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.matrices import DomainMatrix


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
        return sp.Rational(repr(value))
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
        return to_exact(complex(value).real) if complex(value).imag == 0 else sp.sympify(value)
    raise TypeError(f"a {type(value).__name__}")


def is_rational_matrix(M: sp.Matrix) -> bool:
    """True when every entry is a rational number (no symbols, no radicals)."""
    return all(entry.is_Rational for entry in M)


def qq(M: sp.Matrix) -> DomainMatrix:
    """The rational matrix M as a DomainMatrix over QQ (M must be rational)."""
    return DomainMatrix.from_Matrix(M).convert_to(QQ)


def solve_qq(A: DomainMatrix, B: DomainMatrix) -> DomainMatrix:
    """Exact solution X of A X = B over QQ (A square and invertible)."""
    return A.lu_solve(B)


def charpoly_psd(M: sp.Matrix) -> tuple[bool, list]:
    """Decide exactly whether the symmetric rational matrix M is positive semidefinite.

    p(t) = det(t I + M) = prod (t + mu_i) over the real eigenvalues mu_i of M. All
    coefficients of p are >= 0 iff all mu_i >= 0: if some mu_i < 0, p has the
    positive root -mu_i, impossible for a monic polynomial with non-negative
    coefficients. Returns (is_psd, coefficients).
    """
    coeffs = qq(-M).charpoly()  # det(t I - (-M)) = det(t I + M)
    coeffs = [QQ.to_sympy(c) for c in coeffs]
    return all(c >= 0 for c in coeffs), coeffs


def negative_direction(M: sp.Matrix) -> tuple[sp.Matrix, sp.Rational] | None:
    """An exact rational witness v with v^T M v < 0, or None if none was found.

    The eigenvector of the smallest eigenvalue is rounded to rationals and the
    quadratic form re-evaluated exactly, so the witness is checked, not trusted.
    """
    values, vectors = np.linalg.eigh(np.array(M.evalf(), dtype=float))
    v = vectors[:, 0]
    for digits in (6, 9, 12):
        vq = sp.Matrix([sp.Rational(round(float(c) * 10**digits), 10**digits) for c in v])
        form = (vq.T * M * vq)[0, 0]
        if form < 0:
            return vq, form
    return None


def nullspace_qq(M: sp.Matrix) -> list[sp.Matrix]:
    """An exact rational basis of ker M, scaled to integer vectors with gcd 1."""
    if M.cols == 0:
        return []
    rows = qq(M).nullspace().to_Matrix()  # one basis vector per row
    return [primitive(rows.row(i).T) for i in range(rows.rows)]


def rowspace_qq(M: sp.Matrix) -> list[sp.Matrix]:
    """An exact rational basis of the row space of M (as integer column vectors)."""
    rref, pivots = M.rref()
    return [primitive(rref.row(i).T) for i in range(len(pivots))]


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
    """Exact rank of a rational matrix."""
    return qq(M).rank() if M.rows and M.cols else 0


def mul_qq(*matrices: sp.Matrix) -> sp.Matrix:
    """Exact product of rational matrices through QQ (much faster than sympy's Matrix product)."""
    out = qq(matrices[0])
    for M in matrices[1:]:
        out = out * qq(M)
    return out.to_Matrix()


def scaled_rows(scales, M: sp.Matrix) -> sp.Matrix:
    """diag(scales) * M, for factors like D^{1/2} whose entries are not rational."""
    return sp.Matrix([[s * M[i, j] for j in range(M.cols)] for i, s in enumerate(scales)]) if M.rows else M


def linear_forms(M: sp.Matrix, variables) -> sp.Matrix:
    """The column M v as expressions, built term by term (no symbolic matrix product)."""
    v = list(variables)
    return sp.Matrix([sp.Add(*[c * s for c, s in zip(M.row(i), v) if c != 0]) for i in range(M.rows)])


def quadratic_form(W: sp.Matrix, variables) -> sp.Expr:
    """v^T W v as an expanded expression."""
    v = list(variables)
    terms = []
    for i in range(W.rows):
        for j in range(W.cols):
            if W[i, j] != 0:
                terms.append(W[i, j] * v[i] * v[j])
    return sp.Add(*terms)
