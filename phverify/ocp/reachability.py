"""Exact unreachability of a linear DT-OCP's target, certified modulo a prime.

With unbounded inputs, x_{k+1} = A x_k + Bd u_k reaches from x_0 in N steps exactly the affine
set A^N x_0 + span K_N, K_N = [Bd, A Bd, ..., A^(N-1) Bd] (n x Nm). So x_N is unreachable
whatever the input (and whatever bound) when r = x_N - A^N x_0 lies outside span K_N, and

    rank_QQ [K_N | r] >= rank_p [K_N | r] = Nm + 1 > Nm >= rank_QQ K_N

proves it (:mod:`phverify.core.modp`: reduction mod p cannot raise a rank). Word-size arithmetic
only: milliseconds where the exact Krylov matrix over QQ (numerators and denominators growing
with every power of A) takes minutes at n = 100, and the feasibility LP tens of seconds. The
certificate is one-sided: when it does not apply (Nm >= n, or r in span K_N mod p) nothing is
claimed and the LP or the solve decides.
"""
from __future__ import annotations

import flint
import sympy as sp

from phverify.core.cache import RUN_CACHE
from phverify.core.modp import PRIME, UnluckyPrime, hstack, rank_lower_bound, reduce_mod_p, vector_mod_p


class KrylovModP:
    """Powers of A applied to Bd and to x_0, modulo p, extended on demand (one model, one x_0)."""

    def __init__(self, A: sp.Matrix, Bd: sp.Matrix, x0, p: int = PRIME):
        self.A, self.p = reduce_mod_p(A, p), p
        self.blocks = [reduce_mod_p(Bd, p)]     # A^k Bd, k = 0, 1, ...
        self.powers_x0 = [vector_mod_p(x0, p)]  # A^k x_0
        self.n, self.m = A.rows, Bd.cols

    def _extend(self, N: int) -> None:
        while len(self.blocks) < N:
            self.blocks.append(self.A * self.blocks[-1])
        while len(self.powers_x0) <= N:
            self.powers_x0.append(self.A * self.powers_x0[-1])

    def columns(self, N: int, xN) -> flint.nmod_mat:
        """[K_N | x_N - A^N x_0] modulo p."""
        self._extend(N)
        return hstack(*self.blocks[:N], vector_mod_p(xN, self.p) - self.powers_x0[N])


def krylov_mod_p(A: sp.Matrix, Bd: sp.Matrix, x0) -> KrylovModP | None:
    """The Krylov data of an exact rational model, or None (a non-rational matrix, or the rare prime
    that divides one of its denominators)."""
    from phverify.core.qq import is_rational_matrix
    if not (is_rational_matrix(A) and is_rational_matrix(Bd)):
        return None
    try:
        return KrylovModP(A, Bd, x0)
    except UnluckyPrime:
        return None


def unreachable_certificate(krylov: KrylovModP, xN, N: int) -> str | None:
    """Why x_N is unreachable in N steps whatever the input (a proof, see the module docstring), or
    None when this certificate does not decide."""
    if N * krylov.m >= krylov.n:
        return None
    try:
        columns = krylov.columns(N, xN)
    except UnluckyPrime:
        return None
    if rank_lower_bound(columns) < N * krylov.m + 1:
        return None
    return (f"x_N - A^N x_0 lies outside the reachable subspace span[Bd, A Bd, ..., A^(N-1) Bd], of dimension "
            f"at most N m = {N * krylov.m} < n = {krylov.n} (exact: rank {N * krylov.m + 1} modulo the prime "
            f"{krylov.p})")


def spans_state_space(krylov: KrylovModP, N: int) -> bool:
    """Whether span K_N = R^n is proved: rank_p K_N = n (then rank_QQ K_N = n, so every x_N is
    reachable with unbounded inputs). The columns stop growing after n blocks."""
    blocks = min(N, krylov.n)
    if blocks * krylov.m < krylov.n:
        return False
    krylov._extend(blocks)
    return rank_lower_bound(hstack(*krylov.blocks[:blocks])) == krylov.n


def _krylov_of(model, problem) -> KrylovModP | None:
    """The Krylov data of a linear model and the problem's x_0, kept for the run (None: nonlinear
    model, non-rational matrices or an unlucky prime)."""
    L = model.linear
    if L is None:
        return None
    table = RUN_CACHE.krylov.get(model, lambda _: {})
    key = tuple(float(v) for v in problem.x0)
    if key not in table:
        table[key] = krylov_mod_p(L.A, L.Bd, problem.x0)
    return table[key]


def certified_unreachable(model, problem, N: int) -> str | None:
    """:func:`unreachable_certificate` for a linear DiscreteModel and a TransitionProblem, or None
    (nonlinear model, or no certificate)."""
    krylov = _krylov_of(model, problem)
    return None if krylov is None else unreachable_certificate(krylov, problem.xN, N)


def certified_spanning(model, problem, N: int) -> bool:
    """:func:`spans_state_space` for a linear DiscreteModel (False when it cannot be decided)."""
    krylov = _krylov_of(model, problem)
    return krylov is not None and spans_state_space(krylov, N)
