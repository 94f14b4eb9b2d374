"""Exact certificates by arithmetic modulo a prime (python-flint ``nmod_mat``).

Reduction modulo a prime p is a ring homomorphism from the rationals whose denominators p does
not divide onto the field F_p, so it maps every minor of a rational matrix M to the same minor of
M mod p. A minor that is nonzero mod p is therefore nonzero over QQ:

    rank_QQ(M) >= rank_p(M),

a one-sided but rigorous bound, at the cost of machine-word arithmetic (no growth of numerators
and denominators). It proves what needs a *lower* bound on a rank (invertibility: rank_p = n;
a vector outside a column space: rank_p [K | r] = cols(K) + 1); an upper bound (a kernel) still
needs an exact kernel vector over QQ.
"""
from __future__ import annotations

import flint
import sympy as sp

from phverify.core.qq import rank_qq, to_exact, zz

PRIME = (1 << 61) - 1     # a Mersenne prime: p divides a case's denominators only by a coincidence we check


class UnluckyPrime(ValueError):
    """p divides a denominator of the matrix, so M mod p is undefined."""


def reduce_mod_p(M: sp.Matrix, p: int = PRIME) -> flint.nmod_mat:
    """The rational matrix M reduced modulo p (M = Z / d with d the lcm of its denominators)."""
    d, Z = zz(M)
    if d % p == 0:
        raise UnluckyPrime(f"the prime {p} divides a denominator of the matrix")
    inverse = pow(d, -1, p)
    rows, cols = Z.shape
    reduced = flint.nmod_mat(rows, cols, p)
    for i, row in Z.to_sdm().items():     # the non-zero entries only: a 1000 x 1000 band in milliseconds
        for j, v in row.items():
            reduced[i, j] = int(v) * inverse % p
    return reduced


def vector_mod_p(values, p: int = PRIME) -> flint.nmod_mat:
    """A column of numbers, each made exact as everywhere else (:func:`phverify.core.qq.to_exact`:
    a float is the rational it prints as), reduced modulo p."""
    return reduce_mod_p(sp.Matrix([to_exact(v) for v in values]), p)


def rank_lower_bound(M: flint.nmod_mat) -> int:
    """rank_p(M), a lower bound of the rank over QQ of the matrix M reduces."""
    return int(M.rank())


def exact_rank(M: sp.Matrix) -> int:
    """rank_QQ M of a rational matrix: min(rows, cols) at once when M reduced modulo p has that rank
    (reduction cannot raise a rank, and the rank cannot exceed it), else by exact elimination
    (:func:`phverify.core.qq.rank_qq`; a 500 x 500 block of long rationals takes minutes there,
    milliseconds here)."""
    full = min(M.rows, M.cols)
    if not full:
        return 0
    try:
        if rank_lower_bound(reduce_mod_p(M)) == full:
            return full
    except UnluckyPrime:
        pass
    return rank_qq(M)


def inverse_mod_p(A: sp.Matrix, p: int = PRIME) -> flint.nmod_mat:
    """A^{-1} reduced modulo p, for a square rational A invertible over QQ: (A^{-1}) mod p = (A mod p)^{-1}
    when p divides no denominator and not det A (else UnluckyPrime; no determinant is taken first)."""
    try:
        return reduce_mod_p(A, p).inv()
    except ZeroDivisionError:
        raise UnluckyPrime(f"the prime {p} divides the determinant of the matrix") from None


def is_zero(M: flint.nmod_mat) -> bool:
    """Whether every entry of M is 0 modulo its prime (a non-zero entry proves the rational matrix
    it reduces non-zero)."""
    return all(int(v) == 0 for v in M.entries())


def hstack(*blocks: flint.nmod_mat) -> flint.nmod_mat:
    """The blocks side by side (same rows, same modulus)."""
    rows, p = blocks[0].nrows(), blocks[0].modulus()
    cols = sum(b.ncols() for b in blocks)
    entries: list[int] = []
    lists = [b.tolist() for b in blocks]
    for i in range(rows):
        for block in lists:
            entries.extend(int(v) for v in block[i])
    return flint.nmod_mat(rows, cols, entries, p)
