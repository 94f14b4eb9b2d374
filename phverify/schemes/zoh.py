"""The exact (zero-order-hold, sampled-data) discretisation of a linear pH system.

For constant J, R and H(x) = 1/2 x^T Q x, with A = (J - R) Q and u(t) = u_k held constant
on [0, h]:

    x_{k+1} = e^{Ah} x_k + (int_0^h e^{As} ds) B u_k
    supplied    s(z) = int_0^h u_k^T y(t) dt            = z^T S z,   y = B^T Q x(t)
    dissipation d(z) = int_0^h ||R^{1/2} Q x(t)||^2 dt  = z^T W z,   z = (x_k, u_k)

and H(x_{k+1}) - H(x_k) = s(z) - d(z) (the continuous-time energy balance integrated over
one step). All three are computed by block-matrix exponentials (Van Loan 1978): with the
augmented generator Abar = [[A, B], [0, 0]] (z' = Abar z, since u is held), and a symmetric
weight C, int_0^h e^{Abar^T t} C e^{Abar t} dt = F22^T F12 where
expm([[-Abar^T, C], [0, Abar]] h) = [[F11, F12], [0, F22]].

The matrices are floating point (scipy.linalg.expm), not exact rationals. ``phverify study`` and
``phverify compare`` use them as :class:`ZOHModel` (float, solved by :mod:`phverify.ocp.zoh`), the
reference model (the continuous-time problem restricted to piecewise-constant inputs).
``phverify check --scheme exact`` analyses :class:`ExactScheme`'s DiscreteModel: the same floats
as exact binary rationals, with the dissipation form's kernel made exact (it is rational:
:func:`dissipation_normal`), marked ``rounded`` so that no property claims ``proved`` from the
rounded values.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import sympy as sp

from phverify.core.discrete import exact_step
from phverify.core.errors import UnsupportedError
from phverify.core.model import PHSystem
from phverify.core.qq import ldl_psd, mul_qq, row_basis_qq
from phverify.schemes.linear import linear_model

NAME = "exact"
PROVABLE = False          # ZOHModel's float matrices: never routed through the exact LinearMaps proofs


def supports(system: PHSystem) -> str | None:
    """The exact scheme needs constant J, R and a quadratic H."""
    if not system.is_quadratic:
        return "the exact (zero-order-hold) scheme needs a quadratic Hamiltonian"
    for name in ("J", "R", "Q", "B"):
        if getattr(system, name).free_symbols:
            return f"the exact (zero-order-hold) scheme needs a constant {name}"
    return None


def _f(M) -> np.ndarray:
    return np.array(sp.Matrix(M).evalf(17).tolist(), dtype=float)


def van_loan_gramian(Abar: np.ndarray, C: np.ndarray, h: float) -> np.ndarray:
    """int_0^h e^{Abar^T t} C e^{Abar t} dt (symmetrised): one block-matrix exponential (Van Loan) on a
    short interval h / 2^k with ||Abar|| h / 2^k <= 1/2 (where e^{-Abar^T t} cannot grow and cancel), then
    k doublings G(2t) = G(t) + e^{Abar^T t} G(t) e^{Abar t}."""
    k = Abar.shape[0]
    norm = float(np.abs(Abar).sum(axis=1).max(initial=0.0)) * h
    doublings = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    t = h / 2**doublings
    M = np.zeros((2 * k, 2 * k))
    M[:k, :k] = -Abar.T
    M[:k, k:] = C
    M[k:, k:] = Abar
    F = scipy.linalg.expm(M * t)
    E = F[k:, k:]
    G = E.T @ F[:k, k:]
    G = (G + G.T) / 2
    for _ in range(doublings):
        G = G + E.T @ G @ E
        G = (G + G.T) / 2
        E = E @ E
    return G


@dataclass(frozen=True)
class ZOHModel:
    """The zero-order-hold model (float matrices; see the module docstring).

    ``Ad``, ``Bd``: x+ = Ad x + Bd u. ``S``: supplied energy z^T S z; ``W``: dissipated energy
    z^T W z, z = (x, u). Nothing is proved from it: ``linear`` is None on purpose (``phverify check``
    analyses :class:`ExactScheme`'s DiscreteModel instead)."""

    system: PHSystem
    step: sp.Rational
    Ad: np.ndarray
    Bd: np.ndarray
    S: np.ndarray
    W: np.ndarray
    Q: np.ndarray
    scheme: str = NAME
    provable: bool = PROVABLE
    linear: None = None                      # not LinearMaps: nothing exact to prove from

    @property
    def n(self) -> int:
        return self.system.n

    @property
    def m(self) -> int:
        return self.system.m

    @property
    def dissipation_depends_on_input(self) -> bool:
        n = self.n
        return bool(np.abs(self.W[:n, n:]).max(initial=0) > 0 or np.abs(self.W[n:, n:]).max(initial=0) > 0)

    def energy_residual(self, x, u) -> float:
        """H(x+) - H(x) - (supplied - dissipated) at one (x, u) (zero up to round-off)."""
        x, u = np.asarray(x, float), np.asarray(u, float)
        xp = self.Ad @ x + self.Bd @ u
        z = np.concatenate([x, u])
        return 0.5 * xp @ self.Q @ xp - 0.5 * x @ self.Q @ x - (z @ self.S @ z - z @ self.W @ z)


def discretize(system: PHSystem, h=1, gradient: str = "mean") -> ZOHModel:
    """The zero-order-hold model of the linear ``system`` with step ``h`` (``gradient`` is ignored)."""
    reason = supports(system)
    if reason:
        raise UnsupportedError(reason, "use the ddr or midpoint scheme")
    h = exact_step(h)
    hf = float(h)
    J, R, Q, B = (_f(getattr(system, k)) for k in ("J", "R", "Q", "B"))
    n, m = B.shape
    A = (J - R) @ Q
    Abar = np.zeros((n + m, n + m))
    Abar[:n, :n], Abar[:n, n:] = A, B
    E = scipy.linalg.expm(Abar * hf)                # [[e^{Ah}, int e^{As} ds B], [0, I]]
    Ad, Bd = E[:n, :n], E[:n, n:]
    Csup = np.zeros((n + m, n + m))                  # u^T B^T Q x, symmetrised
    Csup[n:, :n] = B.T @ Q
    Csup = (Csup + Csup.T) / 2
    Cdis = np.zeros((n + m, n + m))                  # x^T Q R Q x
    Cdis[:n, :n] = Q @ R @ Q
    S = van_loan_gramian(Abar, Csup, hf)
    W = van_loan_gramian(Abar, (Cdis + Cdis.T) / 2, hf)
    return ZOHModel(system, h, Ad, Bd, S, W, Q)


# ---------------------------------------------------------------------------------------------
# The exact scheme in ``phverify check``: a DiscreteModel of float64 roundings with exact kernels
# ---------------------------------------------------------------------------------------------

ROUNDED = ("e^{Ah} and the Van Loan integrals are float64 (scipy.linalg.expm), stored as the exact "
           "binary rationals of those floats; only the kernels of the dissipation form are exact")
EXACT_UNDER_ROUNDING = ("invertibility", "manifold")     # decided by exact structure, not by rounded values


def dissipation_normal(system: PHSystem) -> sp.Matrix:
    """Rational rows N with ker N = ker W exactly, W the ZOH dissipation form in z = (x, u).

    d(z) = int_0^h ||R^{1/2} Q x(t)||^2 dt with z' = Abar z, so d(z) = 0 iff R Q x(t) = 0 on [0, h]
    (ker R^{1/2} = ker R), iff (x(t) is analytic) every derivative [R Q, 0] Abar^k z vanishes at
    t = 0: ker W is the unobservable subspace of ([R Q, 0], Abar) for every h > 0, and N is an exact
    row basis of its observability matrix (Cayley-Hamilton: k < n + m suffices). Rational, though
    W itself is transcendental in h."""
    n, m = system.n, system.m
    Abar = sp.zeros(n + m, n + m)
    Abar[:n, :n] = mul_qq(system.J - system.R, system.Q)
    Abar[:n, n:] = system.B
    block = sp.Matrix.hstack(mul_qq(system.R, system.Q), sp.zeros(n, m))
    basis = row_basis_qq(block)
    for _ in range(n + m - 1):
        block = mul_qq(block, Abar)
        grown = row_basis_qq(sp.Matrix.vstack(basis, block))
        if grown.rows == basis.rows:       # ker O_{k+1} = ker O_k: the chain of kernels has stopped
            break
        basis = grown
    return basis


def _rational(M: np.ndarray) -> sp.Matrix:
    """The exact binary rationals of a float matrix (no further rounding)."""
    return sp.Matrix(M.shape[0], M.shape[1], [sp.Rational(float(v)) for v in M.ravel()])


def _with_exact_kernel(W: np.ndarray, N: sp.Matrix) -> sp.Matrix:
    """A rational W' = N^T G N with G the (rounded, symmetrised) least-squares fit of the float W: its
    kernel is ker N exactly (G is checked positive definite over QQ), so M = ker W'_xx and the Schur
    complement's kernel come out exact while the entries stay within rounding of W."""
    if N.rows == 0:
        return sp.zeros(W.shape[0], W.shape[0])
    Nf = np.array(N.tolist(), dtype=float)
    pinv = np.linalg.pinv(Nf)                                   # N^T (N N^T)^{-1}
    G = pinv.T @ W @ pinv
    G = _rational((G + G.T) / 2)                                # exactly symmetric: the float average is
    if ldl_psd(G).rank != G.rows:
        raise UnsupportedError("the rounded ZOH dissipation form lost rank (its integral is below float64 "
                               "resolution)", "use a larger step h")
    return mul_qq(N.T, G, N)


class ExactScheme:
    """``--scheme exact`` in ``phverify check``: the zero-order-hold model as a DiscreteModel.

    x+ = e^{Ah} x + (int e^{As} ds) B u, l = z^T S z = h u^T y with the mean output
    y = (1/h) int_0^h B^T Q x(t) dt, and d = z^T W z (module docstring). The matrices are float64
    roundings (``rounded`` on the model): a property decided from their values is at most ``passed``,
    with the rounding named; the invertibility (an explicit step) and the manifold
    M = {x : d(x, 0) = 0} = ker [R Q; R Q A; ...] (:func:`dissipation_normal`) are exact."""

    NAME = NAME

    def supports(self, system: PHSystem) -> str | None:
        return supports(system)

    def discretize(self, system: PHSystem, h: sp.Rational, gradient: str = "mean"):
        floats = discretize(system, h)
        n, hf = system.n, float(h)
        Cy = _rational(2 * floats.S[n:, :n] / hf)
        Dy = _rational(floats.S[n:, n:] / hf)
        W = _with_exact_kernel(floats.W, dissipation_normal(system))
        return linear_model(
            system, h, NAME, _rational(floats.Ad), _rational(floats.Bd), Cy, Dy, W,
            equations=[("x_{k+1} = e^{Ah} x_k + \\textstyle\\int_0^h e^{As} ds\\, B u_k,\\ A = (J - R)Q", ""),
                       ("y_k = \\tfrac{1}{h}\\textstyle\\int_0^h B^\\top Q x(t)\\, dt", ""),
                       ("\\text{dissipated} = \\textstyle\\int_0^h \\|R^{1/2} Q x(t)\\|^2 dt", "z^\\top W z")],
            covered_by_theorem_9=False, rounded=ROUNDED, exact_under_rounding=EXACT_UNDER_ROUNDING,
            exact_dissipation_kernel=True, F_text="F with F^T F = W_xx / h; M = ker [R Q; R Q A; ...] exactly")


SCHEME = ExactScheme()
