"""Exact unreachability of a linear DT-OCP's target, certified modulo a prime.

With unbounded inputs, x_{k+1} = A x_k + Bd u_k reaches from x_0 in N steps exactly the affine
set A^N x_0 + span K_N, K_N = [Bd, A Bd, ..., A^(N-1) Bd] (n x Nm). So x_N is unreachable
whatever the input (and whatever bound) when r = x_N - A^N x_0 lies outside span K_N, and

    rank_QQ [K_N | r] >= rank_p [K_N | r] >= b_N + 1 > b_N >= rank_QQ K_N

proves it (:mod:`phverify.core.modp`: reduction mod p cannot raise a rank). The upper bound b_N
comes from exact ranks r_j = rank_QQ K_j of the first few blocks (EXACT_BLOCKS): A maps
K_j / K_(j-1) onto K_(j+1) / K_j, so the increments r_(j+1) - r_j never grow and
r_N <= r_J + (N - J)(r_J - r_(J-1)) (a chain driven at two neighbouring masses gains one
dimension per step, not m = 2). Word-size arithmetic for the big matrix: milliseconds where the
exact Krylov matrix over QQ (numerators and denominators growing with every power of A) takes
minutes at n = 100, and the feasibility LP seconds to minutes. The certificate is one-sided: when
it does not apply (b_N >= n, or r in span K_N mod p) nothing is claimed and the LP or the solve
decides. It speaks about x_0 and x_N as the problem stores them (floats, each read as the rational
it prints as); it is withdrawn when r lies within 1e-9 of span K_N in floating point, where a
target the user wrote exactly (e.g. 1/3) may be reachable though its stored decimal is not.
"""
from __future__ import annotations

import flint
import numpy as np
import sympy as sp

from phverify.core.cache import RUN_CACHE
from phverify.core.modp import (
    PRIME,
    UnluckyPrime,
    exact_rank,
    hstack,
    inverse_mod_p,
    rank_lower_bound,
    reduce_mod_p,
    vector_mod_p,
)
from phverify.core.qq import is_rational_matrix, mul_qq, qq

EXACT_BLOCKS = 4          # Krylov blocks whose ranks are computed over QQ for the bound b_N
NEAR_SPAN = 1e-9          # relative float distance of r to span K_N below which no certificate is given


class KrylovModP:
    """The Krylov data of one model: powers of A applied to Bd modulo p (extended on demand), the
    exact ranks of the first blocks, float twins for the rounding guard, and, per x_0 asked about,
    the powers A^k x_0 modulo p."""

    def __init__(self, A: sp.Matrix, Bd: sp.Matrix, p: int = PRIME):
        self._start(reduce_mod_p(A, p), reduce_mod_p(Bd, p), np.array(A, dtype=float), np.array(Bd, dtype=float), p)
        self.exact_A, self.exact_blocks = A, [Bd]
        self.ranks: list[int] = []
        self.step_blocks: tuple | None = None

    def _start(self, A_p, Bd_p, float_A, float_Bd, p: int) -> None:
        self.A, self.p = A_p, p
        self.blocks = [Bd_p]                    # A^k Bd, k = 0, 1, ...
        self.n, self.m = A_p.nrows(), Bd_p.ncols()
        self.float_A, self.float_Bd = float_A, float_Bd
        self._powers: dict[tuple[float, ...], list] = {}   # x_0 -> [A^k x_0 mod p, k = 0, 1, ...]
        self._spanning_from: int | None = None             # a block count at which K_j spans R^n (mod p)

    @classmethod
    def from_step(cls, L, float_A: np.ndarray, float_Bd: np.ndarray, p: int = PRIME) -> KrylovModP:
        """The Krylov data of LinearMaps L from its sparse step coordinates (no dense exact A): with
        T = X_w and T Xn_w = Xn_w T (J_- and J_+ commute for the DDR and the midpoint rule),
        A = Xn_w T^{-1} and Bd = Xn_u - A X_u, so modulo p one inverse of T gives A and Bd, and

            T^j K_j = [Xn_w^i T^(j-1-i) C]_(i < j),   C = T Bd = T Xn_u - Xn_w X_u,

        a sparse matrix of small entries with the rank of K_j (T^j is invertible)."""
        C, T = L.step, L.coordinates
        n = T.rows
        Xn_w, Xn_u, X_u = C.Xn[:, :n], C.Xn[:, n:], C.X[:, n:]
        T_inverse = L.coordinates_inverse_mod_p if p == PRIME else inverse_mod_p(T, p)   # shared with L's input facts
        A_p = reduce_mod_p(Xn_w, p) * T_inverse
        Bd_p = reduce_mod_p(Xn_u, p) - A_p * reduce_mod_p(X_u, p) if X_u.cols else reduce_mod_p(Xn_u, p)
        self = cls.__new__(cls)
        self._start(A_p, Bd_p, float_A, float_Bd, p)
        self.step_blocks = (T, Xn_w, mul_qq(T, Xn_u) - mul_qq(Xn_w, X_u) if X_u.cols else mul_qq(T, Xn_u))
        self.ranks = []
        return self

    def _exact_rank(self, j: int) -> int:
        """rank_QQ K_j: of the dense exact blocks, or of T^j K_j in the step coordinates (computed only
        when a certificate needs them: at n = 1000 with m = 500 one rank takes minutes)."""
        if j == 1:
            return exact_rank(self.exact_blocks[0] if self.step_blocks is None else self.step_blocks[2])
        if self.step_blocks is None:
            self.exact_blocks.append(mul_qq(self.exact_A, self.exact_blocks[-1]))
            return exact_rank(sp.Matrix.hstack(*self.exact_blocks))
        T, Xn_w, C = self.step_blocks
        blocks = []
        for i in range(j):
            block = C
            for _ in range(j - 1 - i):
                block = mul_qq(T, block)
            for _ in range(i):
                block = mul_qq(Xn_w, block)
            blocks.append(block)
        return exact_rank(sp.Matrix.hstack(*blocks))

    def _extend(self, blocks: int) -> None:
        """A^k Bd for k < blocks, modulo p."""
        while len(self.blocks) < blocks:
            self.blocks.append(self.A * self.blocks[-1])

    def _power_x0(self, x0, N: int) -> flint.nmod_mat:
        """A^N x_0 modulo p."""
        powers = self._powers.setdefault(tuple(map(float, x0)), [])
        if not powers:
            powers.append(vector_mod_p(x0, self.p))
        while len(powers) <= N:
            powers.append(self.A * powers[-1])
        return powers[N]

    def columns(self, N: int, x0, xN) -> flint.nmod_mat:
        """[K_N | x_N - A^N x_0] modulo p, with K_N cut to its first n blocks (the same span, by
        Cayley-Hamilton, over QQ and over F_p alike)."""
        blocks = min(N, self.n)
        self._extend(blocks)
        return hstack(*self.blocks[:blocks], vector_mod_p(xN, self.p) - self._power_x0(x0, N))

    def rank_bound(self, N: int) -> int:
        """b_N >= rank_QQ K_N from the exact ranks of the first min(N, EXACT_BLOCKS) blocks (module
        docstring); at most min(n, Nm)."""
        J = min(N, EXACT_BLOCKS)
        while len(self.ranks) < J:
            self.ranks.append(self._exact_rank(len(self.ranks) + 1))
        last = self.ranks[J - 1]
        step = last - (self.ranks[J - 2] if J > 1 else 0)
        return min(self.n, N * self.m, last + (N - J) * step)

    def spans(self, N: int) -> bool:
        """Whether span K_N = R^n is proved: rank_p K_j = n for some j <= N (then rank_QQ K_N = n, so every
        x_N is reachable with unbounded inputs). Tried at j = j_0, 2 j_0, 4 j_0, ... and min(N, n) with
        j_0 m >= n, so a model driven at many inputs stops after a few blocks (the columns stop growing
        after n blocks)."""
        last, blocks = min(N, self.n), -(-self.n // self.m)
        if self._spanning_from is not None and self._spanning_from <= last:
            return True
        tried: list[int] = []
        while blocks <= last and (not tried or tried[-1] < last):
            tried.append(blocks)
            blocks = min(2 * blocks, last)
        for blocks in tried:
            self._extend(blocks)
            if rank_lower_bound(hstack(*self.blocks[:blocks])) == self.n:
                self._spanning_from = blocks        # K_j spans for every j >= blocks
                return True
        return False

    def near_span_in_floats(self, N: int, x0, xN) -> bool:
        """Whether r = x_N - A^N x_0 lies within NEAR_SPAN (relative) of span K_N in double precision
        (least squares on unit columns): then the stored target may be an exactly reachable one rounded."""
        blocks, block, x = [], self.float_Bd, np.array([float(v) for v in x0])
        for k in range(N):
            if k < self.n:
                blocks.append(block)
                block = self.float_A @ block
            x = self.float_A @ x
        r = np.asarray(xN, dtype=float) - x
        K = np.hstack(blocks)
        K = K / np.maximum(np.linalg.norm(K, axis=0), 1e-300)
        coefficients, *_ = np.linalg.lstsq(K, r, rcond=None)
        return bool(np.linalg.norm(r - K @ coefficients) <= NEAR_SPAN * (1.0 + np.linalg.norm(r)))


def krylov_mod_p(A: sp.Matrix, Bd: sp.Matrix) -> KrylovModP | None:
    """The Krylov data of an exact rational model, or None (a non-rational matrix, or the rare prime
    that divides one of its denominators)."""
    if not (is_rational_matrix(A) and is_rational_matrix(Bd)):
        return None
    try:
        return KrylovModP(A, Bd)
    except UnluckyPrime:
        return None


def unreachable_certificate(krylov: KrylovModP, x0, xN, N: int) -> str | None:
    """Why x_N is unreachable from x_0 in N steps whatever the input (a proof, see the module
    docstring), or None when this certificate does not decide. The cheap cases first: K_N spanning
    R^n modulo p (nothing to certify), then the bound b_N = Nm of N steps of m inputs; the exact
    ranks of the first blocks only when those do not decide."""
    n, m = krylov.n, krylov.m
    if N * m >= n and krylov.spans(N):
        return None
    rank_p: int | None = None
    if N * m < n:
        rank_p = _augmented_rank(krylov, x0, xN, N)
        if rank_p is None:
            return None
        if rank_p >= N * m + 1:
            return _certificate(krylov, x0, xN, N, N * m, f"N m = {N} x {m} columns")
    bound = krylov.rank_bound(N)
    if bound >= n:
        return None
    rank_p = _augmented_rank(krylov, x0, xN, N) if rank_p is None else rank_p
    if rank_p is None or rank_p < bound + 1:
        return None
    return _certificate(krylov, x0, xN, N, bound, f"exact ranks of the first {min(N, EXACT_BLOCKS)} blocks")


def _certificate(krylov: KrylovModP, x0, xN, N: int, bound: int, why: str) -> str | None:
    """The certificate's text for rank_p [K_N | r] = bound + 1 > bound >= rank_QQ K_N, unless r lies within
    rounding of span K_N in floats (:meth:`KrylovModP.near_span_in_floats`: then it is withdrawn)."""
    if krylov.near_span_in_floats(N, x0, xN):
        return None
    return (f"x_N - A^N x_0 lies outside the reachable subspace span[Bd, A Bd, ..., A^(N-1) Bd], of dimension "
            f"at most {bound} < n = {krylov.n} (exact: rank {bound + 1} modulo the prime {krylov.p}, and the "
            f"dimension bounded by {why})")


def _augmented_rank(krylov: KrylovModP, x0, xN, N: int) -> int | None:
    """rank_p [K_N | x_N - A^N x_0], or None for the rare prime that divides a denominator of x_0, x_N."""
    try:
        return rank_lower_bound(krylov.columns(N, x0, xN))
    except UnluckyPrime:
        return None


def _krylov_of(model) -> KrylovModP | None:
    """The Krylov data of a linear model, kept for the run (None: nonlinear model, non-rational
    matrices or an unlucky prime)."""
    L = model.linear
    if L is None:
        return None
    return RUN_CACHE.krylov.get(model, lambda _: krylov_mod_p(L.A, L.Bd) if L.dense_is_cheap else _from_step(L))


def _from_step(L) -> KrylovModP | None:
    """:meth:`KrylovModP.from_step` when T and Xn_w commute exactly (sparse products), else the dense
    exact route (the maps made from the step)."""
    from phverify.numeric.compile import float_maps
    C, T = L.step, L.coordinates
    Xn_w, S_T = qq(C.Xn[:, :T.rows]).to_sparse(), qq(T).to_sparse()
    if S_T * Xn_w != Xn_w * S_T:
        return krylov_mod_p(L.A, L.Bd)
    f = float_maps(L)
    try:
        return KrylovModP.from_step(L, f.A, f.Bd)
    except UnluckyPrime:
        return None


def certified_unreachable(model, x0, xN, N: int) -> str | None:
    """:func:`unreachable_certificate` for a linear DiscreteModel, or None (nonlinear model, or no
    certificate)."""
    krylov = _krylov_of(model)
    return None if krylov is None else unreachable_certificate(krylov, x0, xN, N)


def certified_spanning(model, N: int) -> bool:
    """:meth:`KrylovModP.spans` for a linear DiscreteModel (False when it cannot be decided)."""
    krylov = _krylov_of(model)
    return krylov is not None and krylov.spans(N)
