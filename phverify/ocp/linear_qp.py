"""The DT-OCP of a linear model solved by its structure (no NLP transcription):

    min sum_{k<N} z_k^T S z_k,  z_k = (x_k, u_k),  S = model.stage_cost_matrix()
    s.t. x_{k+1} = A x_k + Bd u_k,  x_0 = x0,  x_N = xN,  |u_k,i| <= u_max,  |x_k,i| <= x_max (0 < k < N).

S may be indefinite off the dynamics. On the dynamics, sum_k E(z_k) with
E(z) = 1/2 (A x + Bd u)^T Q (A x + Bd u) - 1/2 x^T Q x telescopes to H(x_N) - H(x_0), a
constant, so the problem has the same minimisers as  min sum_k z_k^T W z_k  with
W = S - E, the model's dissipation form (model.linear.W, exact; PSD): a convex QP. S = E + W
and W PSD are checked numerically; a model whose balance does not hold is refused.

The minimisers need not be unique (DDR: W has no u-block, and M may carry zero-cost
motions), so the KKT matrix of the QP can be singular. Every Newton step is therefore a
proximal-point step (proximal method of multipliers): the Hessian gets rho I on the inputs
and the multipliers' block -rho I (rho = PROXIMAL relative to the Hessian's scale), which
makes the KKT matrix nonsingular (the Hessian is then positive definite on the null space
of the constraints, and rank-deficient dynamics are regularised), while the right-hand side is the exact
KKT residual, so the iterates converge to a minimiser of the unregularised QP (the
proximal term vanishes at a fixed point). One banded LU (LAPACK dgbtrf, variables ordered
stage by stage [x_k, u_k, lambda_k], bandwidth 2n + m - 1) per matrix, each solve refined
against the same matrix (dgbmv). Without active bounds the equality-constrained problem
is solved by proximal steps on one factorisation (its optimum is optimal for the bounded
problem when it satisfies the bounds: convexity); otherwise a Mehrotra predictor-corrector
primal-dual interior-point loop runs around the same step, one factorisation per iteration.
The reported cost is sum_k z_k^T S z_k evaluated on the dynamics as H(x_N) - H(x_0) + sum_k z_k^T W z_k
(see _reduced_cost: the same value, without the S-form's cancellation).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg import blas, lapack

from phverify.core.discrete import DiscreteModel
from phverify.core.errors import UnsupportedError
from phverify.ocp import interior_point as ipm
from phverify.ocp import step_qp
from phverify.ocp.interior_point import INACCURATE, cost_error, judged, max_step
from phverify.ocp.solution import OCPSolution
from phverify.ocp.step_qp import StepQP, uses_step_coordinates
from phverify.schemes.zoh import ZOHModel

SOLUTIONS_KEPT = 32           # solve_linear_ocp's solutions kept per model


def _np(M) -> np.ndarray:
    from phverify.numeric.compile import _np as exact_floats
    return exact_floats(M)


def float_maps(L):
    from phverify.numeric.compile import float_maps as maps
    return maps(L)


@dataclass(frozen=True)
class QuadraticStage:
    """The float data of a linear DT-OCP: x+ = A x + Bd u, supplied energy z^T S z, dissipated
    energy z^T W z with z = (x, u), and H = 1/2 x^T Q x."""

    A: np.ndarray
    Bd: np.ndarray
    S: np.ndarray
    W: np.ndarray
    Q: np.ndarray
    exact_rank: int | None = None       # W's rank in exact arithmetic, when W is rational


def quadratic_stage(model: DiscreteModel | ZOHModel) -> QuadraticStage:
    """The QP data of a linear model: a DiscreteModel's float maps (:func:`float_maps`: its exact
    matrices correctly rounded, or beyond EXACT_DENSE_MAX states floats from the sparse step), or the
    zero-order-hold model's float matrices as they are. W's exact rank is that of the step's sparse D
    when there is a step (W = S^{-T} D S^{-1}, S invertible)."""
    if isinstance(model, ZOHModel):
        A, Bd, S, W, Q = (np.asarray(M, dtype=float) for M in (model.Ad, model.Bd, model.S, model.W, model.Q))
        return QuadraticStage(A, Bd, S, W, Q)
    if model.linear is None:
        raise UnsupportedError("the structured QP solver needs a linear model (constant J, R)",
                               "use phverify.solve_ocp (IPOPT) for state-dependent J(x), R(x)")
    from phverify.core.qq import is_rational_matrix, rank_qq
    L = model.linear
    f = float_maps(L)
    if L.dense_is_cheap:
        S = _np(model.stage_cost_matrix())
        rank = rank_qq(L.W) if is_rational_matrix(L.W) else None
    else:         # l = h u^T (Cy x + Dy u) = z^T S z
        n, h = model.n, float(model.step)
        E = np.zeros((n + model.m, n + model.m))
        E[n:, :] = h * np.hstack([f.Cy, f.Dy])
        S = (E + E.T) / 2
        assert L.step is not None, "maps that are not cheap are made from the step"
        rank = rank_qq(L.step.D)
    return QuadraticStage(f.A, f.Bd, S, f.W, _np(model.system.Q), rank)


@dataclass(frozen=True)
class _Pattern:
    """Band storage positions of the KKT matrix for one horizon N (cheap index arithmetic)."""

    size: int
    flat: np.ndarray          # indices into the (2kl+ku+1, size) band storage (Fortran order)
    source: np.ndarray        # which template entry each position takes
    stage: np.ndarray         # which stage each position belongs to


class LinearQP:
    """Structured solver of the linear DT-OCP for one linear model; build once, solve many."""

    def __init__(self, model: DiscreteModel | ZOHModel):
        stage = quadratic_stage(model)
        self.model = model
        self.A, self.Bd, self.Q, self.S = stage.A, stage.Bd, stage.Q, stage.S
        n, m = self.A.shape[0], self.Bd.shape[1]
        self.n, self.m = n, m
        # W: the model's exact dissipation form (correctly rounded: its structural zeros stay zero, which
        # matters because the optimum drifts to |x| ~ N along M); the balance S = E + W is re-checked here
        AB = np.hstack([self.A, self.Bd])
        E = 0.5 * AB.T @ self.Q @ AB
        E[:n, :n] -= 0.5 * self.Q
        W = stage.W
        W = (W + W.T) / 2
        scale = max(1.0, np.abs(self.S).max(), np.abs(E).max())
        if np.abs(self.S - E - W).max() > 1e-9 * scale or np.linalg.eigvalsh(W).min() < -1e-9 * scale:
            raise UnsupportedError("the stage cost is not H(x+) - H(x) + a positive semidefinite dissipation form "
                                   "(the model's energy balance does not hold), so the QP is not convex",
                                   "use phverify.solve_ocp (IPOPT)")
        self.W = W
        # the objective is evaluated as sum_k ||G z_k||^2 with G^T G = W (rank r rows): the quadratic form
        # z^T W z itself cancels catastrophically when |z| is large and G z small (on M)
        lam, V = np.linalg.eigh(W)
        r = _exact_rank(stage.exact_rank, lam)
        keep = np.argsort(lam)[::-1][:r]
        self.G = (np.sqrt(np.maximum(lam[keep], 0.0))[:, None] * V[:, keep].T)
        self.hessian = 2 * W                                  # of z^T W z
        b = 2 * n + m
        self.block = b
        self.kl = self.ku = b - 1 + 0                         # coupling lambda_k <-> x_{k+1} stays inside b - 1
        self.rho = ipm.PROXIMAL * max(1.0, np.abs(self.hessian).max())
        # local template on [x_k, u_k, lambda_k, x_{k+1}] (stage k owns everything except x_{k+1}'s Hessian)
        T = np.zeros((b + n, b + n))
        T[:n + m, :n + m] = self.hessian
        T[n + m:b, :n] = -self.A
        T[n + m:b, n:n + m] = -self.Bd
        T[n + m:b, b:] = np.eye(n)
        T[:n, n + m:b] = -self.A.T
        T[n:n + m, n + m:b] = -self.Bd.T
        T[b:, n + m:b] = np.eye(n)
        self.template = T
        self._patterns: dict = {}
        self.solutions: dict = {}     # solve_linear_ocp's solutions of this model, kept for the run

    # ---- structure -------------------------------------------------------------------------------------------
    def _pattern(self, N: int) -> _Pattern:
        if N in self._patterns:
            return self._patterns[N]
        n, b, kl, ku = self.n, self.block, self.kl, self.ku
        r, c = np.nonzero(np.ones_like(self.template))
        keep = ~((r >= b) & (c >= b))                        # x_{k+1} x x_{k+1}: the next stage's
        r, c = r[keep], c[keep]
        k = np.arange(N)[:, None]
        rows = (k * b + r[None]).ravel()
        cols = (k * b + c[None]).ravel()
        size = N * b + n
        ldab = 2 * kl + ku + 1
        flat = (kl + ku + rows - cols) + cols * ldab
        source = np.tile(r * (b + n) + c, N)
        stage = np.repeat(np.arange(N), len(r))
        pattern = _Pattern(size, flat, source, stage)
        if len(self._patterns) > 8:
            self._patterns.clear()
        self._patterns[N] = pattern
        return pattern

    def _band_small(self, N: int) -> np.ndarray:
        p = self._pattern(N)
        ldab = 2 * self.kl + self.ku + 1
        ab = np.zeros(ldab * p.size)
        ab[p.flat] = self.template.ravel()[p.source]
        return ab.reshape(p.size, ldab).T.copy(order="F")    # column j holds K[:, j] in band rows

    def _band(self, N: int) -> np.ndarray:
        """Band storage (LAPACK dgbtrf layout, Fortran order) of the KKT matrix without barrier terms.
        The matrix is block-Toeplitz, so its band columns repeat with period b = 2n + m: the columns of
        stage 0, of an interior stage, of stage N - 1 and of x_N are taken from the N = 3 matrix."""
        if N <= 3:
            return self._band_small(N)
        b, n = self.block, self.n
        if not hasattr(self, "_periodic"):
            small = self._band_small(3)
            self._periodic = (small[:, :b], small[:, b:2 * b], small[:, 2 * b:])
        first, interior, last = self._periodic
        ldab, size = first.shape[0], N * b + n
        out = np.empty((size, ldab))                         # out.T is the band, Fortran-ordered
        out[:b] = first.T
        out[b:(N - 1) * b].reshape(N - 2, b, ldab)[:] = interior.T[None]
        out[(N - 1) * b:] = last.T
        return out.T

    def _assemble(self, N: int, diag_x: np.ndarray, diag_u: np.ndarray, fixed: np.ndarray, shift: float):
        """Band storage of the KKT matrix with barrier diagonals diag_x (N+1, n), diag_u (N, m) and
        -shift on the multipliers' diagonal.
        ``fixed`` (flat indices) get identity rows/columns (x_0, x_N: their steps are 0)."""
        n, m, b, kl, ku = self.n, self.m, self.block, self.kl, self.ku
        size = N * b + n
        ab = self._band(N)
        dpos = kl + ku                                       # band row of the diagonal
        idx = np.arange(size)
        extra = np.zeros(size)
        st = idx[:N * b].reshape(N, b)
        extra[st[:, :n].ravel()] += diag_x[:N].ravel()
        extra[st[:, n:n + m].ravel()] += diag_u.ravel()
        extra[st[:, n + m:].ravel()] -= shift                   # proximal on the multipliers too: rank-
        extra[N * b:] += diag_x[N]                              # deficient dynamics (uncontrollable parts)
        ab[dpos, :] += extra
        if len(fixed):
            for j in fixed:   # zero row j and column j, unit diagonal
                lo, hi = max(0, j - ku), min(size, j + kl + 1)
                ab[dpos + j - np.arange(lo, hi), np.arange(lo, hi)] = 0.0   # row j: K[j, c] at (dpos + j - c, c)
                ab[dpos - ku:dpos + kl + 1, j] = 0.0                          # column j
                ab[dpos, j] = 1.0
        return ab

    # ---- solve -----------------------------------------------------------------------------------------------
    def solve(self, problem, N: int, x0=None, xN=None, start: str = "structured",
              timeout: float | None = None) -> OCPSolution:
        """The optimum for horizon N (x0, xN default to the problem's). ``timeout`` (seconds, wall time):
        checked between steps; when exceeded the solution is returned unsuccessful with IPOPT's status
        name Maximum_WallTime_Exceeded."""
        t0 = time.perf_counter()
        deadline = t0 + timeout if timeout else np.inf
        n, m, b = self.n, self.m, self.block
        x0 = np.asarray(problem.x0 if x0 is None else x0, dtype=float)
        xN = np.asarray(problem.xN if xN is None else xN, dtype=float)
        ub = problem.u_max if problem.u_max is not None else np.inf
        xb = getattr(problem, "x_max", None)
        xb = xb if xb is not None else np.inf
        fixed = np.concatenate([np.arange(n), N * b + np.arange(n)])
        bounded_u = np.isfinite(ub)
        bounded_x = np.isfinite(xb) and N > 1
        # primal start: the straight line, zero input, multipliers zero
        s = np.linspace(0, 1, N + 1)[:, None]
        X = (1 - s) * x0 + s * xN
        U = np.zeros((N, m))
        Lam = np.zeros((N, n))
        zeros_x, zeros_u = np.zeros((N + 1, n)), np.zeros((N, m))

        # 1) equality-constrained optimum: proximal steps on one factorisation, optimal if inside the bounds;
        #    when they stall (an ill-conditioned transfer), Newton steps without the multipliers' proximal term
        iterations, converged = 0, False
        for shift in (self.rho, 0.0):
            try:
                factor = self._factor(N, zeros_x, zeros_u + self.rho, fixed, shift)
            except np.linalg.LinAlgError:
                continue
            Xs, Us, Ls, more, converged = self._equality_phase(N, factor, x0, xN, X, U, Lam, deadline)
            iterations += more
            if converged or shift == self.rho:     # the proximal phase's iterate unless the plain one converged
                X, U, Lam = Xs, Us, Ls
            if converged:
                break
        timed_out = time.perf_counter() > deadline
        inside = (not bounded_u or np.abs(U).max(initial=0) <= ub) and \
                 (not bounded_x or np.abs(X[1:N]).max(initial=0) <= xb)
        if timed_out:
            status = "Maximum_WallTime_Exceeded"
        elif not inside:
            X, U, Lam, more, status = self._interior_point(N, problem, x0, xN, ub, xb, X, U, Lam, fixed,
                                                             bounded_u, bounded_x, deadline)
            iterations += more
        else:
            status = "Solve_Succeeded" if converged else "Maximum_Iterations_Exceeded"
        defects = X[1:] - _mul(X[:-1], self.A.T) - _mul(U, self.Bd.T)
        violation = float(np.abs(defects).max(initial=0.0))
        bound_violation = max(float(np.abs(U).max(initial=0) - ub) if bounded_u else 0.0,
                              float(np.abs(X[1:N]).max(initial=0) - xb) if bounded_x else 0.0, 0.0)
        cost = self._reduced_cost(X, U)
        scale = 1.0 + np.abs(X).max() + np.abs(U).max(initial=0)
        error = cost_error(Lam, defects)
        status, success = judged(status, violation, bound_violation, scale, cost, error)
        return OCPSolution(X, U, cost, status, success, iterations, max(violation, bound_violation),
                           time.perf_counter() - t0, start, cost_error=error)

    def _equality_phase(self, N, factor, x0, xN, X, U, Lam, deadline):
        """Proximal Newton steps of the equality-constrained QP from (X, U, Lam) on one factorisation:
        each right-hand side is the exact KKT residual, so a fixed point is a KKT point of the
        unregularised QP. They stop when the last step is negligible or the objective settled (the
        steps decrease the convex objective until rounding in the gradient, |x| |W| eps, keeps them from
        shrinking further); after PROXIMAL_STEPS, converged only if the KKT residuals are at rounding
        level (:meth:`_kkt_small`)."""
        settled, previous = 0, np.inf
        cost_scale = 1.0 + 0.5 * abs(float(x0 @ self.Q @ x0)) + 0.5 * abs(float(xN @ self.Q @ xN))
        for iteration in range(1, ipm.PROXIMAL_STEPS + 1):
            if time.perf_counter() > deadline:
                return X, U, Lam, iteration - 1, False
            rX, rU, rL = self._residuals(X, U, Lam, x0, None, None)
            dX, dU, dL = self._newton(N, factor, rX, rU, rL, refine=0)   # the next step corrects it
            X, U, Lam = X + dX, U + dU, Lam + dL
            X[0], X[N] = x0, xN
            if np.abs(dX).max() <= ipm.STEP_TOLERANCE * (1.0 + np.abs(X).max()) and \
                    np.abs(dU).max(initial=0) <= ipm.STEP_TOLERANCE * (1.0 + np.abs(U).max(initial=0)):
                return X, U, Lam, iteration, True
            value = self._reduced_cost(X, U)
            settled = settled + 1 if abs(previous - value) <= ipm.COST_TOLERANCE * cost_scale else 0
            previous = value
            if settled >= 2:
                return X, U, Lam, iteration, True
        return X, U, Lam, ipm.PROXIMAL_STEPS, self._kkt_small(X, U, Lam, *self._residuals(X, U, Lam, x0, None, None))

    def _primal_scale(self, X, U) -> float:
        """The size of the terms of the dynamics x_{k+1} - A x_k - Bd u_k (their residual's scale)."""
        return 1.0 + np.abs(X).max() * (1.0 + np.abs(self.A).max()) + np.abs(U).max(initial=0) * np.abs(self.Bd).max()

    def _kkt_small(self, X, U, Lam, rX, rU, rL) -> bool:
        """Both KKT residuals at the rounding level of the terms they sum (relative TOLERANCE)."""
        dual_scale = 1.0 + np.abs(self.hessian).max() * (np.abs(X).max() + np.abs(U).max(initial=0)) + \
            np.abs(Lam).max(initial=0) * (1.0 + np.abs(self.A).max() + np.abs(self.Bd).max())
        dual = max(np.abs(rX).max(), np.abs(rU).max(initial=0))
        return bool(dual <= ipm.TOLERANCE * dual_scale and np.abs(rL).max() <= ipm.TOLERANCE * self._primal_scale(X, U))

    def _reduced_cost(self, X, U) -> float:
        """H(x_N) - H(x_0) + sum_k z_k^T W z_k: the objective sum_k z_k^T S z_k on the dynamics, evaluated
        without the cancellation of the S-form (whose terms telescope only up to the dynamics' rounding,
        |x| eps per step; at N = 10^4 that costs ~1e-6 relative, the W-form ~1e-12)."""
        Z = np.hstack([X[:-1], U])
        dH = 0.5 * float(X[-1] @ self.Q @ X[-1]) - 0.5 * float(X[0] @ self.Q @ X[0])
        return dH + float(np.square(_mul(Z, self.G.T)).sum())

    def _factor(self, N, diag_x, diag_u, fixed, shift: float | None = None):
        """LU factors of the KKT matrix with Hessian diagonals diag_x, diag_u added and -shift on the
        multipliers' diagonal (default rho), and its band."""
        ab = self._assemble(N, diag_x, diag_u, fixed, self.rho if shift is None else shift)
        band = np.asfortranarray(ab[self.kl:, :])            # the (kl + ku + 1)-row band without LU fill rows
        lu, piv, info = lapack.dgbtrf(ab, self.kl, self.ku, overwrite_ab=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"banded KKT factorisation failed (dgbtrf info {info})")
        return lu, piv, band

    def _flat(self, X, U, Lam) -> np.ndarray:
        N = U.shape[0]
        return np.concatenate([np.hstack([X[:N], U, Lam]).ravel(), X[N]])

    def _unflat(self, v, N):
        n, m, b = self.n, self.m, self.block
        D = v[:N * b].reshape(N, b)
        X = np.vstack([D[:, :n], v[N * b:][None]])
        return X, np.ascontiguousarray(D[:, n:n + m]), np.ascontiguousarray(D[:, n + m:])

    def _newton(self, N, factor, rX, rU, rL, refine: int = ipm.REFINEMENT_STEPS):
        """Solve K d = -(rX, rU, rL) for the factored (proximally regularised) K, refined against K."""
        lu, piv, band = factor
        rhs = -self._flat(rX, rU, rL)
        rhs[:self.n] = 0.0
        rhs[N * self.block:] = 0.0
        d, info = lapack.dgbtrs(lu, self.kl, self.ku, rhs, piv)
        size = len(rhs)
        floor = 1e-15 * (1.0 + np.abs(rhs).max())
        for _ in range(refine):
            r = rhs - blas.dgbmv(size, size, self.kl, self.ku, 1.0, band, d)
            if np.abs(r).max() <= floor:
                break
            dd, info = lapack.dgbtrs(lu, self.kl, self.ku, r, piv)
            d = d + dd
        return self._unflat(d, N)

    def _residuals(self, X, U, Lam, x0, ZX, ZU):
        """Gradient of the Lagrangian (rX (N+1, n), rU (N, m)) and the dynamics defects rL (N, n).
        ZX, ZU: net bound multipliers (z_upper - z_lower) added to the gradient, or None."""
        n = self.n
        Z = np.hstack([X[:-1], U])
        G = _mul(Z, self.hessian)
        rX = np.zeros_like(X)
        rX[:-1] = G[:, :n] - _mul(Lam, self.A)
        rX[1:] += Lam
        rU = G[:, n:] - _mul(Lam, self.Bd)
        if ZX is not None:
            rX = rX + ZX
        if ZU is not None:
            rU = rU + ZU
        rX[0] = 0.0
        rX[-1] = 0.0
        rL = X[1:] - _mul(X[:-1], self.A.T) - _mul(U, self.Bd.T)
        return rX, rU, rL

    def _interior_point(self, N, problem, x0, xN, ub, xb, X, U, Lam, fixed, bounded_u, bounded_x, deadline=np.inf):
        """Mehrotra predictor-corrector on the box bounds (inputs; states 0 < k < N)."""
        n, m = self.n, self.m
        mask_x = np.zeros((N + 1, n), dtype=bool)
        if bounded_x:
            mask_x[1:N] = True
        mask_u = np.full((N, m), bounded_u)
        lo_u, hi_u = (-ub, ub) if bounded_u else (-1.0, 1.0)
        lo_x, hi_x = (-xb, xb) if bounded_x else (-1.0, 1.0)
        # start strictly inside the box
        margin_u = 1e-2 * (hi_u - lo_u)
        margin_x = 1e-2 * (hi_x - lo_x)
        U = np.where(mask_u, np.clip(U, lo_u + margin_u, hi_u - margin_u), U)
        X = np.where(mask_x, np.clip(X, lo_x + margin_x, hi_x - margin_x), X)
        scale = 1.0 + np.abs(self.hessian).max() * (1.0 + np.abs(U).max() + np.abs(X).max())
        zlu = np.where(mask_u, scale * 1e-2, 0.0)
        zuu = zlu.copy()
        zlx = np.where(mask_x, scale * 1e-2, 0.0)
        zux = zlx.copy()
        count = mask_u.sum() + mask_x.sum()
        status = "Maximum_Iterations_Exceeded"
        iteration = 0
        # slacks are variables of their own (s_l = w - l up to rounding): recomputing them from w
        # would cancel catastrophically next to a bound
        slu = np.where(mask_u, U - lo_u, 1.0)
        suu = np.where(mask_u, hi_u - U, 1.0)
        slx = np.where(mask_x, X - lo_x, 1.0)
        sux = np.where(mask_x, hi_x - X, 1.0)
        for iteration in range(1, ipm.MAX_ITERATIONS + 1):  # noqa: B007 (the count is read after the loop)
            if time.perf_counter() > deadline:
                status = "Maximum_WallTime_Exceeded"
                break
            rX, rU, rL = self._residuals(X, U, Lam, x0, zux - zlx, zuu - zlu)
            gap = float((slu * zlu).sum() + (suu * zuu).sum() + (slx * zlx).sum() + (sux * zux).sum())
            mu = gap / max(count, 1)
            res_d = max(np.abs(rX).max(), np.abs(rU).max())
            res_p = np.abs(rL).max()
            cost_scale = 1.0 + abs(float(np.einsum("ij,ij->", _mul(np.hstack([X[:-1], U]), self.W),
                                                   np.hstack([X[:-1], U]))))
            if res_p <= ipm.TOLERANCE * (1 + np.abs(X).max()) and res_d <= ipm.TOLERANCE * scale and \
                    gap <= ipm.TOLERANCE * 1e-2 * cost_scale:
                status = "Solve_Succeeded"
                break
            Sx = np.where(mask_x, zlx / slx + zux / sux, 0.0)
            Su = np.where(mask_u, zlu / slu + zuu / suu, 0.0)
            factor = self._factor(N, Sx, Su + self.rho, fixed)   # proximal on the inputs: nonsingular

            def direction(sig_mu, corr_lu, corr_uu, corr_lx, corr_ux):
                # (H + Sigma) dw + C^T dl = -r_d + (sig_mu - c_l)/s_l - z_l - (sig_mu - c_u)/s_u + z_u
                bu = np.where(mask_u, (sig_mu - corr_lu) / slu - zlu - (sig_mu - corr_uu) / suu + zuu, 0.0)
                bx = np.where(mask_x, (sig_mu - corr_lx) / slx - zlx - (sig_mu - corr_ux) / sux + zux, 0.0)
                dX, dU, dL = self._newton(N, factor, rX - bx, rU - bu, rL)
                dzlu = np.where(mask_u, (sig_mu - corr_lu - slu * zlu - zlu * dU) / slu, 0.0)
                dzuu = np.where(mask_u, (sig_mu - corr_uu - suu * zuu + zuu * dU) / suu, 0.0)
                dzlx = np.where(mask_x, (sig_mu - corr_lx - slx * zlx - zlx * dX) / slx, 0.0)
                dzux = np.where(mask_x, (sig_mu - corr_ux - sux * zux + zux * dX) / sux, 0.0)
                return dX, dU, dL, dzlu, dzuu, dzlx, dzux

            def step_lengths(dX, dU, dzlu, dzuu, dzlx, dzux):
                ap = min(max_step(slu, dU, mask_u), max_step(suu, -dU, mask_u),
                         max_step(slx, dX, mask_x), max_step(sux, -dX, mask_x))
                ad = min(max_step(zlu, dzlu, mask_u), max_step(zuu, dzuu, mask_u),
                         max_step(zlx, dzlx, mask_x), max_step(zux, dzux, mask_x))
                return ap, ad

            zero_u, zero_x = np.zeros_like(U), np.zeros_like(X)
            aff = direction(0.0, zero_u, zero_u, zero_x, zero_x)
            ap, ad = step_lengths(aff[0], aff[1], *aff[3:])
            gap_aff = float(((slu + ap * aff[1]) * (zlu + ad * aff[3]))[mask_u].sum()
                            + ((suu - ap * aff[1]) * (zuu + ad * aff[4]))[mask_u].sum()
                            + ((slx + ap * aff[0]) * (zlx + ad * aff[5]))[mask_x].sum()
                            + ((sux - ap * aff[0]) * (zux + ad * aff[6]))[mask_x].sum())
            sigma = (gap_aff / gap) ** 3 if gap > 0 else 0.0
            cen = direction(sigma * mu, aff[1] * aff[3], -aff[1] * aff[4], aff[0] * aff[5], -aff[0] * aff[6])
            dX, dU, dL, dzlu, dzuu, dzlx, dzux = cen
            ap, ad = step_lengths(dX, dU, dzlu, dzuu, dzlx, dzux)
            ap, ad = min(1.0, ipm.FRACTION_TO_BOUNDARY * ap), min(1.0, ipm.FRACTION_TO_BOUNDARY * ad)
            X, U, Lam = X + ap * dX, U + ap * dU, Lam + ad * dL
            slu, suu = np.where(mask_u, slu + ap * dU, 1.0), np.where(mask_u, suu - ap * dU, 1.0)
            slx, sux = np.where(mask_x, slx + ap * dX, 1.0), np.where(mask_x, sux - ap * dX, 1.0)
            zlu, zuu, zlx, zux = zlu + ad * dzlu, zuu + ad * dzuu, zlx + ad * dzlx, zux + ad * dzux
            X[0], X[N] = x0, xN
        return X, U, Lam, iteration + 1, status


def uniform_bounds(problem) -> bool:
    """Whether the problem has one bound for all inputs and one for all states (or none): the only
    bounds the structured QP takes."""
    return not isinstance(problem.u_max, tuple) and not isinstance(problem.x_max, tuple)


def settled(solution: OCPSolution) -> bool:
    """A structured solve that no fallback engine would improve: a success, or a near-feasible
    optimum flagged Inaccurate_Solution (double precision is the limit, not the method)."""
    return solution.success or solution.status == INACCURATE


BAND_BUDGET = 2**30     # bytes of the banded KKT matrix a solve may allocate (the LU and its copy double it)


def band_bytes(n: int, m: int, N: int) -> int:
    """Bytes of the banded KKT matrix of horizon N: (3 (2n + m) - 2) band rows of N (2n + m) + n columns.
    The band is dense in n (bandwidth 2n + m - 1), so n = 1000 needs 1 GiB per 10 steps."""
    b = 2 * n + m
    return 8 * (3 * (b - 1) + 1) * (N * b + n)


def beyond_budget(model, N: int, problem=None) -> str | None:
    """Why the structured QP does not attempt horizon N of this linear model, or None: a large model's
    sparse step-coordinate QP (phverify.ocp.step_qp) refuses the problem's bounds or its factorisations
    would exceed step_qp.FACTOR_BUDGET; another model's banded KKT matrix exceeds BAND_BUDGET (a direct
    IPOPT transcription of the dense A is larger still)."""
    if model.linear is None:
        return None
    if uses_step_coordinates(model):
        why = StepQP.refusal(problem) if problem is not None else None
        if why:
            return why
        solver = structured_solver(model)
        assert isinstance(solver, StepQP)
        need = solver.factor_bytes(N)
        if need <= step_qp.FACTOR_BUDGET:
            return None
        return (f"the sparse step-coordinate QP's factorisation at N = {N} would take about {need / 2**30:.1f} GiB "
                f"(budget {step_qp.FACTOR_BUDGET / 2**30:.0f} GiB; extrapolated from its fill at N = "
                f"{step_qp.FILL_TRIAL})")
    need = band_bytes(model.n, model.m, N)
    if need <= BAND_BUDGET:
        return None
    return (f"the structured QP's banded KKT matrix at N = {N} would take {need / 2**30:.1f} GiB (budget "
            f"{BAND_BUDGET / 2**30:.0f} GiB; its bandwidth 2n + m - 1 = {2 * model.n + model.m - 1} is dense in n)")


def structured_attempt(model, problem, horizon: int, x0=None, xN=None, timeout: float | None = None) \
        -> OCPSolution | None:
    """:func:`solve_linear_ocp`, or None where the structured QP cannot take the problem (bounds per
    component, a model it refuses) or breaks down numerically."""
    if not uniform_bounds(problem):
        return None
    try:
        return solve_linear_ocp(model, problem, horizon, x0, xN, timeout=timeout)
    except (np.linalg.LinAlgError, FloatingPointError, ValueError, UnsupportedError):
        return None


def _exact_rank(exact: int | None, eigenvalues) -> int:
    """W's exact rank when known, else by a relative tolerance on its eigenvalues."""
    if exact is not None:
        return exact
    return int(np.sum(eigenvalues > 1e-12 * max(1.0, float(np.abs(eigenvalues).max()))))


def _mul(Z: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Z @ M for a tall (N, k) Z and a small M, single-threaded (a threaded BLAS call on this shape
    stalls when the cores are shared)."""
    return np.einsum("ij,jk->ik", Z, M)


def structured_solver(model) -> LinearQP | StepQP:
    """The model's structured solver, built once: StepQP for a large model with sparse step
    coordinates (phverify.ocp.step_qp.uses_step_coordinates), else LinearQP."""
    from phverify.core.cache import RUN_CACHE
    return RUN_CACHE.qp_solvers.get(model, lambda model: StepQP(model) if uses_step_coordinates(model)
                                    else LinearQP(model))


def solve_linear_ocp(model, problem, horizon: int, x0=None, xN=None, timeout: float | None = None) -> OCPSolution:
    """Drop-in for phverify.solve_ocp on linear models: the structured interior-point QP solve.
    The solver (float matrices, reduced Hessian, KKT template) is built once per model, and each
    solve is kept for the run (the turnpike asks before its sweep whether a large model's QP ends
    near-feasible, and the sweep then takes that solve); callers copy before changing its arrays."""
    solver = structured_solver(model)
    start = problem.x0 if x0 is None else x0
    end = problem.xN if xN is None else xN
    key = (horizon, tuple(map(float, start)), tuple(map(float, end)), repr((problem.u_max, problem.x_max)), timeout)
    if key in solver.solutions:
        return solver.solutions[key]
    solution = solver.solve(problem, horizon, x0, xN, timeout=timeout)
    if solution.status != "Maximum_WallTime_Exceeded":      # a timed-out solve is not a verdict to keep
        if len(solver.solutions) >= SOLUTIONS_KEPT:
            solver.solutions.pop(next(iter(solver.solutions)))
        solver.solutions[key] = solution
    return solution
