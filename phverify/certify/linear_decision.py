"""Strict dissipativity of a linear scheme decided exactly, from its dissipation form.

Setting. A linear scheme whose energy balance is H(x+) - H(x) = l(x, u) - d(x, u) with
d(x, u) = z^T W z, z = (x, u), W symmetric (DDR: W_xu = W_uu = 0; midpoint and the exact
sampled-data scheme: d depends on u). Strict dissipativity with storage H w.r.t. a subspace
M = ker N and alpha(r) = c^2 r^2 (Definition 2) reads

    d(x, u) >= c^2 dist(x, M)^2   for all (x, u).                                   (*)

Criterion (what this module decides).
1. If W is not positive semidefinite, (*) fails: some z has d(z) < 0 (an exact witness).
2. If W >= 0, then W_ux x lies in ran W_uu for every x, min over u of d(x, u) is attained at
   u*(x) = -K x for any solution K of W_uu K = W_ux, and equals x^T S x with the Schur complement
   S = W_xx - W_xu K = W_xx - W_xu W_uu^+ W_ux (independent of the solution K chosen). So (*) is
   S - c^2 P >= 0, P the orthogonal projector onto M's normal space ran N^T.
3. Some c > 0 works  iff  ker S is contained in M (i.e. N v = 0 for every v in ker S).
   Necessity: v in ker S with N v != 0 gives d(v, u*(v)) = 0 < c^2 dist(v, M)^2 -- that
   (x, u) = (v, -K v) is the counterexample returned. Sufficiency and the best constant: then
   the rows of N lie in ran S, N = Y S for a solution Y of S Y^T = N^T, and
   S >= c^2 N^T (N N^T)^{-1} N  iff  c^2 <= 1 / lambda_max(G^{-1} K_N)  with G = N N^T and
   K_N = N S^+ N^T = N Y^T. So the best c^2 is 1 / (largest root of det(K_N - lambda G)),
   a rational when M has codimension 1, an algebraic number otherwise.
4. M = R^n (N has no rows): (*) holds for every c but says nothing (dist = 0); reported as such.

For rational W (midpoint, DDR) every step is exact over QQ, and the result is re-checked:
S - c^2 P >= 0 by an exact LDL^T elimination (with c^2 itself when rational, else with a
rational lower bound of it), the counterexample by evaluating d exactly (= 0) and N v != 0.
For float W (the exact sampled-data scheme) the same steps run in floating point with stated
tolerances, and the status is never ``proved``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import cast

import numpy as np
import sympy as sp

from phverify.core.qq import is_rational_matrix, ldl_psd, nullspace_qq, quadratic_value_qq, row_basis_qq
from phverify.schemes.zoh import ZOHModel

RANK_TOLERANCE = 1e-10      # float case: eigenvalues below this times max(1, |W|) count as zero


@dataclass
class Decision:
    """The outcome. ``status``: proved / failed (exact rationals), passed / failed (floats).
    ``c2``: the best c^2 (sympy number, exact case) and ``c``: its square root as a float;
    ``c2_certified``: the rational value for which S - c^2 P >= 0 was verified exactly.
    ``counterexample``: (x, u) with d(x, u) = 0 (or < 0) and dist(x, M) > 0."""

    status: str
    exact: bool
    evidence: str
    c2: object = None
    c: float | None = None
    c2_certified: object = None
    counterexample: tuple | None = None
    schur: object = None
    kernel_schur: list = field(default_factory=list)

    def to_json(self) -> dict:
        out = {"status": self.status, "exact": self.exact, "evidence": self.evidence,
               "method": "Schur complement, exact over QQ" if self.exact else "Schur complement, floating point",
               "c": self.c, "c2": None if self.c2 is None else str(self.c2),
               "c2_certified": None if self.c2_certified is None else str(self.c2_certified)}
        if self.counterexample is not None:
            x, u = self.counterexample
            out["counterexample"] = {"x": [str(v) for v in x], "u": [str(v) for v in u]}
        return out


def _solve_any(A: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    """One exact solution X of A X = B (free parameters set to 0); A X = B is re-checked."""
    if A.rows == 0 or B.cols == 0:
        return sp.zeros(A.cols, B.cols)
    X, params = A.gauss_jordan_solve(B)
    X = X.subs({p: 0 for p in params})
    assert (A * X - B).is_zero_matrix
    return X


def _projector(N: sp.Matrix) -> sp.Matrix:
    return N.T * (N * N.T).inv() * N


def decide(W, normal, n: int) -> Decision:
    """Decide (*) for the dissipation form z^T W z (z = (x, u), x in R^n) w.r.t. M = ker ``normal``
    (rows; rational for the exact decision). Exact over QQ when W and normal are rational."""
    if isinstance(W, sp.MatrixBase) and is_rational_matrix(sp.Matrix(W)) and \
            (normal is None or is_rational_matrix(sp.Matrix(normal))):
        return _decide_exact(sp.Matrix(W), sp.Matrix(normal) if normal is not None else sp.zeros(0, n), n)
    return _decide_float(np.asarray(np.array(W, dtype=float)), None if normal is None else
                         np.array(np.array(normal, dtype=float)).reshape(-1, n), n)


def _decide_exact(W: sp.Matrix, N: sp.Matrix, n: int) -> Decision:
    W = (W + W.T) / 2
    ldl = ldl_psd(W)
    if not ldl.psd:
        z = ldl.witness
        assert z is not None, "ldl_psd gives a witness when the matrix is not psd"
        return Decision("failed", True, f"the dissipation form is not positive semidefinite: d(z) = {ldl.value} < 0",
                        counterexample=(list(z[:n]), list(z[n:])))
    N = row_basis_qq(N)
    Wxx, Wxu, Wuu = W[:n, :n], W[:n, n:], W[n:, n:]
    K = _solve_any(Wuu, Wxu.T)                       # u*(x) = -K x minimises d(x, .)
    S = Wxx - Wxu * K
    kernel = nullspace_qq(S)
    for v in kernel:
        if N.rows and not (N * v).is_zero_matrix:
            u = -K * v
            z = sp.Matrix.vstack(v, u)
            value = quadratic_value_qq(W, z)
            assert value == 0
            return Decision("failed", True,
                            "min over u of d(x, u) is the Schur complement S of W; ker S is not contained in M: "
                            f"x = {list(v)} with u = {list(u)} dissipates exactly 0 while dist(x, M) > 0",
                            c2=sp.Integer(0), c=0.0, counterexample=(list(v), list(u)), schur=S, kernel_schur=kernel)
    if N.rows == 0:
        return Decision("proved", True, "M is the whole space: dist(x, M) = 0, (*) holds trivially (it is not strict)",
                        schur=S, kernel_schur=kernel)
    Y = _solve_any(S, N.T)                           # N^T = S Y^T: the rows of N lie in ran S
    KN, G = N * Y, N * N.T
    KN = (KN + KN.T) / 2
    lam = sp.Symbol("lam")
    poly = sp.Poly((KN - lam * G).det(), lam)
    roots = sp.real_roots(poly)
    lam_max = max(roots, key=lambda r: float(r))
    c2 = sp.nsimplify(1 / lam_max) if lam_max.is_Rational else 1 / lam_max
    if c2.is_Rational:
        certified = c2
    else:
        certified = sp.Rational(float(c2) * (1 - 1e-9)).limit_denominator(10**12)
        certified = min(certified, sp.Rational(float(c2) * (1 - 1e-9)))
    P = _projector(N)
    check = ldl_psd(S - certified * P)
    assert check.psd, "S - c^2 P is not positive semidefinite: the decision is wrong"
    return Decision("proved", True,
                    "ker S (S = Schur complement of W, min over u of d) lies in M; best c^2 = "
                    f"1/lambda_max(G^-1 N S^+ N^T) = {c2}; S - c^2 P >= 0 checked exactly (LDL^T over QQ)",
                    c2=c2, c=float(sp.sqrt(c2)), c2_certified=certified, schur=S, kernel_schur=kernel)


def _decide_float(W: np.ndarray, N: np.ndarray | None, n: int) -> Decision:
    W = (W + W.T) / 2
    scale = max(1.0, float(np.abs(W).max(initial=0.0)))
    tol = RANK_TOLERANCE * scale
    lam, V = np.linalg.eigh(W)
    if lam.min(initial=0.0) < -tol:
        z = V[:, 0]
        return Decision("failed", False, f"the dissipation form has a negative eigenvalue {lam[0]:.3g}",
                        counterexample=(list(z[:n]), list(z[n:])))
    Wxx, Wxu, Wuu = W[:n, :n], W[:n, n:], W[n:, n:]
    K = np.linalg.pinv(Wuu, rcond=RANK_TOLERANCE, hermitian=True) @ Wxu.T if Wuu.size else np.zeros((0, n))
    S = Wxx - Wxu @ K
    S = (S + S.T) / 2
    mu, U = np.linalg.eigh(S)
    kernel = [U[:, i] for i in range(n) if mu[i] <= tol]
    if N is None or N.shape[0] == 0:
        return Decision("passed", False, "M is the whole space: (*) holds trivially (it is not strict)",
                        schur=S, kernel_schur=kernel)
    Qn, _ = np.linalg.qr(N.T)                         # orthonormal basis of the normal space
    for v in kernel:
        if np.linalg.norm(Qn.T @ v) > 1e-7:
            u = -K @ v
            return Decision("failed", False,
                            f"(floating point) ker S is not contained in M: x = {np.round(v, 6).tolist()} with "
                            f"u = {np.round(u, 6).tolist()} dissipates "
                            f"{float(np.concatenate([v, u]) @ W @ np.concatenate([v, u])):.2g}"
                            " while dist(x, M) > 0", c2=0.0, c=0.0, counterexample=(list(v), list(u)),
                            schur=S, kernel_schur=kernel)
    Sp = np.linalg.pinv(S, rcond=RANK_TOLERANCE, hermitian=True)
    lam_max = float(np.linalg.eigvalsh(Qn.T @ Sp @ Qn).max())
    c2 = 1.0 / lam_max
    return Decision("passed", False,
                    f"(floating point, tolerance {RANK_TOLERANCE:g} relative) ker S lies in M; best c^2 = {c2:.6g}",
                    c2=c2, c=float(np.sqrt(c2)), schur=S, kernel_schur=kernel)


def decide_model(model, normal=None) -> Decision:
    """Decide (*) for a linear DiscreteModel (``model.linear.W``, M = its manifold unless ``normal`` is
    given) or a phverify.schemes.zoh.ZOHModel (M = ``normal``, default: ker S itself)."""
    if isinstance(model, ZOHModel):
        if normal is None:
            normal = schur_normal(model)
        return decide(model.W, normal, model.n)
    if normal is None:
        from phverify.numeric.geometry import derive_manifold
        normal = derive_manifold(model).normal
    return decide(model.linear.W, normal, model.n)


def schur_normal(model) -> np.ndarray:
    """Float rows N with ker N = ker S (S: Schur complement of the float dissipation form): the smallest
    subspace w.r.t. which (*) can hold; phverify study uses it as the exact scheme's M_h."""
    d = _decide_float(np.asarray(model.W), None, model.n)
    S = cast(np.ndarray, d.schur)    # _decide_float's Schur complement (None only when W is not psd)
    mu, U = np.linalg.eigh(S)
    tol = RANK_TOLERANCE * max(1.0, float(np.abs(model.W).max()))
    return U[:, mu > tol].T
