"""The conservative manifold M = {x : F(x) = 0}, F(x) = R(x)^{1/2} Q J_-(x)^{-1} x
(paper, Assumption 8 and Proposition 4), in closed form where possible, and the
distance dist(x, M).

* Constant J, R: M = ker(G Q J_-^{-1}) is a subspace; an exact rational basis of its
  normal space gives the equations n_i^T x = 0.
* State-dependent: each component of F is factored; factors shown non-zero for every
  real x (positive or negative by sympy) are dropped, the remaining factors give the
  equations. When all equations are linear forms, M is again a subspace.
dist(x, M) is an orthogonal projection for subspaces, and otherwise the closest of the
local nearest points found from a few starts: Newton's method on the KKT system of
min ||y - x|| s.t. y in M (CasADi's C++ rootfinder, all points at once; a point is kept
only at a strict local minimum), and IPOPT for the points where Newton did not get one.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np
import sympy as sp

from phverify.core.discrete import DiscreteModel
from phverify.core.qq import kernel_matrix_qq, linear_forms, mul_qq, row_basis_qq, sstr_fast
from phverify.numeric.compile import _np, to_casadi

ANCHOR_COUNT = 64       # points projected once to seed nearest-point solves on curved M
ANCHOR_RADIUS = 5.0
NEAREST_ANCHORS = 3
STACK_FROM = 8          # from this many points on, nearest-point problems are solved stacked
STACK_MAX = 128         # at most this many per stacked solve
NEWTON_ITERATIONS = 30  # Newton steps on a nearest-point KKT system before IPOPT takes over the point
NEWTON_TOL = 1e-12      # |g| at a converged nearest point (IPOPT's tol on the same problem)
IPOPT_FEASIBILITY = 1e-8  # an IPOPT nearest point's first-order distance to M, relative to max(1, |y - x|)


@dataclass(frozen=True)
class Manifold:
    """M = {x : e(x) = 0 for every e in ``equations``}; ``normal`` (rows) when M is a subspace."""

    states: tuple
    equations: tuple
    normal: sp.Matrix | None
    dropped_factors: tuple = ()      # factors of F shown non-zero everywhere
    undecided_factors: tuple = ()    # factors whose sign sympy could not decide (kept in equations)
    notes: tuple = field(default_factory=tuple)
    tangent: sp.Matrix | None = None     # a known basis of M (columns): else the kernel basis of ``normal``

    @property
    def is_subspace(self) -> bool:
        return self.normal is not None

    @property
    def dimension(self) -> int | None:
        return len(self.states) - self.normal.rows if self.normal is not None else None   # self.is_subspace

    @cached_property
    def tangent_basis(self) -> list:
        if not self.is_subspace:
            return []
        K = self.tangent if self.tangent is not None else kernel_matrix_qq(self.normal)   # nullspace_qq's columns
        return [K[:, j] for j in range(K.cols)]

    @cached_property
    def _normal_orthonormal(self) -> np.ndarray:
        assert self.normal is not None, "only a subspace M has a normal space"
        N = _np(self.normal).reshape(self.normal.rows, len(self.states))     # correctly rounded
        if N.shape[0] == 0:
            return np.zeros((len(self.states), 0))
        q, _ = np.linalg.qr(N.T)
        return q

    def distance(self, X: np.ndarray) -> np.ndarray:
        """dist(x, M) for each row of X (shape (k, n))."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if self.is_subspace:
            return np.linalg.norm(X @ self._normal_orthonormal, axis=1)
        return np.linalg.norm(X - self.nearest_points(X), axis=1)

    def project(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if self.is_subspace:
            U = self._normal_orthonormal
            return X - (X @ U) @ U.T
        return self.nearest_points(X)

    @property
    def aux(self) -> int:
        """Auxiliary variables of the nearest-point problems (an implicit M has x^aut)."""
        return 0

    @cached_property
    def _constraints(self) -> ca.Function:
        """g(y, a) with M = {y : g(y, a) = 0 for some a} (here a is empty)."""
        n = len(self.states)
        y, a = ca.SX.sym("y", n), ca.SX.sym("a", self.aux)
        g = to_casadi(self.equations, list(self.states), [y[i] for i in range(n)])
        return ca.Function("g", [y, a], [g])

    def _solver(self, K: int):
        """IPOPT for K stacked problems min ||y_i - p_i||^2 s.t. g(y_i, a_i) = 0, built once per K."""
        cache = self.__dict__.setdefault("_solvers", {})
        if K not in cache:
            n, k = len(self.states), self.aux
            Y, A, P = ca.SX.sym("Y", n, K), ca.SX.sym("A", k, K), ca.SX.sym("P", n, K)
            g = self._constraints.map(K)(Y, A)
            nlp = {"x": ca.vertcat(ca.vec(Y), ca.vec(A)), "p": ca.vec(P), "f": ca.sumsqr(Y - P), "g": ca.vec(g)}
            opts: dict[str, str | int | float | bool] = {
                "ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-12, "ipopt.max_iter": 150,
                "show_eval_warnings": False}   # trial steps may leave the domain (e.g. cosh overflow)
            cache[K] = ca.nlpsol("nearest", "ipopt", nlp, opts), int(g.numel())
        return cache[K]

    @cached_property
    def _kkt(self) -> tuple[ca.Function, ca.Function]:
        """The nearest-point problem's KKT residual r(w, x) and (r, dr/dw), for w = (y, a, lam), the
        Lagrangian L = ||y - x||^2 / 2 + lam^T g(y, a) and r = (grad_(y, a) L, g)."""
        n, k = len(self.states), self.aux
        y, a, x = ca.SX.sym("y", n), ca.SX.sym("a", k), ca.SX.sym("x", n)
        g = self._constraints(y, a)
        lam = ca.SX.sym("lam", g.numel())
        lagrangian = ca.sumsqr(y - x) / 2 + ca.dot(lam, g)
        w = ca.vertcat(y, a, lam)
        r = ca.vertcat(ca.gradient(lagrangian, ca.vertcat(y, a)), g)
        return ca.Function("r", [w, x], [r]), ca.Function("kkt", [w, x], [r, ca.jacobian(r, w)])

    @cached_property
    def _newton_rootfinder(self) -> ca.Function | None:
        """CasADi's ``newton`` rootfinder on r(w, x) = 0 (every iteration in C++); None when the KKT
        Jacobian is structurally singular (e.g. M given by a constant equation), so IPOPT decides alone."""
        residual, _ = self._kkt
        try:
            return ca.rootfinder("nearest_newton", "newton", residual, {
                "error_on_fail": False, "max_iter": NEWTON_ITERATIONS, "abstol": NEWTON_TOL / 100,
                "abstolStep": 1e-16, "show_eval_warnings": False})
        except RuntimeError:
            return None

    def _mapped(self, name: str, K: int) -> ca.Function:
        """The Newton rootfinder (``"newton"``) or the KKT residual and Jacobian (``"kkt"``) mapped over K
        rows, built once per K."""
        cache = self.__dict__.setdefault("_kkt_maps", {})
        if (name, K) not in cache:
            f = self._newton_rootfinder if name == "newton" else self._kkt[1]
            assert f is not None, "Newton's method is only called when it is available"
            cache[name, K] = f.map(K)
        return cache[name, K]

    def _kkt_rows(self, W: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The KKT residual (K, d) and its Jacobian (K, d, d) at the rows of W = (y, a, lam) for the rows of X."""
        K, d = W.shape
        r, J = self._mapped("kkt", K)(W.T, X.T)
        return np.array(r).T, np.array(J).reshape(d, K, d).transpose(1, 0, 2)

    def _newton(self, starts: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Local nearest points of the rows of X by Newton's method on the KKT system of
        min ||y - x||^2 s.t. g(y, a) = 0 from the rows of ``starts`` (a = y, lam = 0 at the start), all rows
        at once. A row is kept only where Newton converged (|grad L| <= 100 NEWTON_TOL) to a regular point
        of M (g's Jacobian of full row rank, and |g| / its smallest singular value, the first-order distance
        to M, at most NEWTON_TOL: a tiny |g| where g is flat is not on M) that is a strict local minimum (the
        Hessian of L positive definite on the kernel of g's Jacobian), the kind of point IPOPT returns; the
        other rows are NaN."""
        K, n = X.shape
        Y = np.full((K, n), np.nan)
        if self._newton_rootfinder is None:
            return Y
        nz = n + self.aux
        d = int(self._kkt[0].sparsity_in(0).numel())
        w0 = np.concatenate([starts, starts[:, : self.aux], np.zeros((K, d - nz))], axis=1)
        W = np.array(self._mapped("newton", K)(w0.T, X.T)).T
        r, J = self._kkt_rows(W, X)
        ok = (np.all(np.isfinite(r), axis=1) & np.all(np.isfinite(J), axis=(1, 2))
              & (np.max(np.abs(r[:, :nz]), axis=1) <= 100 * NEWTON_TOL))
        rows = np.flatnonzero(ok)
        rows = rows[_regular_strict_minima(J[rows], r[rows, nz:], nz)]
        Y[rows] = W[rows, :n]
        return Y

    def _solve(self, starts: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Nearest points of the rows of X from the rows of ``starts`` (a = y at the start): Newton's method
        (:meth:`_newton`) for every row, one stacked IPOPT solve for the rows where it did not reach a local
        minimum; NaN rows where that solve fails (it fails as a whole)."""
        Y = self._newton(starts, X)
        missing = np.flatnonzero(~np.all(np.isfinite(Y), axis=1))
        if missing.size:
            rest = self._solve_ipopt(starts[missing], X[missing])
            if rest is not None:
                Y[missing] = rest
        return Y

    def _solve_ipopt(self, starts: np.ndarray, X: np.ndarray) -> np.ndarray | None:
        """Nearest points of the rows of X from the rows of ``starts`` by IPOPT (a = y at start); None on
        failure. IPOPT's feasibility test is on |g|, which a point far from M passes where g is flat (a
        product of factors near their crossing): a row whose first-order distance to M, the least-squares
        step |dg^+ g|, exceeds IPOPT_FEASIBILITY max(1, |y - x|) is NaN."""
        K, n = X.shape
        solver, ng = self._solver(K)
        z0 = np.concatenate([starts.ravel(), starts[:, : self.aux].ravel()])
        sol = solver(x0=z0, p=X.ravel(), lbg=np.zeros(ng), ubg=np.zeros(ng))
        if not solver.stats()["success"]:
            return None
        z = np.array(sol["x"]).ravel()
        Y, aux = z[: K * n].reshape(K, n), z[K * n:].reshape(K, self.aux)
        W = np.concatenate([Y, aux, np.zeros((K, ng // K))], axis=1)
        r, J = self._kkt_rows(W, X)
        nz = n + self.aux
        with np.errstate(all="ignore"):
            step = np.linalg.norm((np.linalg.pinv(J[:, nz:, :nz], rcond=1e-12) @ r[:, nz:, None])[..., 0], axis=1)
        far = ~(step <= IPOPT_FEASIBILITY * np.maximum(1.0, np.linalg.norm(Y - X, axis=1)))
        Y[far] = np.nan
        return Y

    @cached_property
    def _anchors(self) -> list:
        """Known points of M that seed the nearest-point solves (IPOPT finds local minima of
        ||y - x||): projections of a fixed set of points, grown by every solve."""
        n = len(self.states)
        seeds = np.random.default_rng(0).uniform(-ANCHOR_RADIUS, ANCHOR_RADIUS, size=(ANCHOR_COUNT, n))
        anchors = [np.zeros(n)] if self._on_manifold(np.zeros(n)) else []
        solved = [self._stacked_or_single(start, seeds) for start in (seeds, np.zeros_like(seeds))]
        Y = np.stack(solved)                       # (start, seed, n); NaN rows where a solve failed
        d = np.linalg.norm(Y - seeds[None], axis=2)
        closest = np.argmin(np.where(np.isfinite(d), d, np.inf), axis=0)
        anchors += list(Y[closest, np.arange(len(seeds))])
        return [a for a in anchors if np.all(np.isfinite(a))]

    def _stacked_or_single(self, starts: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Local nearest points of the rows of X from the rows of ``starts``: one stacked solve, and for the
        rows it left unsolved (its IPOPT part failed as a whole) one solve per row (NaN where those fail too)."""
        Y = self._solve(starts, X)
        unsolved = np.flatnonzero(~np.all(np.isfinite(Y), axis=1))
        for i in unsolved if len(X) > 1 else ():
            Y[i] = self._solve(starts[i:i + 1], X[i:i + 1])[0]
        return Y

    def _on_manifold(self, x: np.ndarray) -> bool | np.bool_:
        y = self._solve(x[None], x[None])
        return bool(np.linalg.norm(y[0] - x) < 1e-9)      # False where the solve failed (NaN)

    def _local_nearest(self, x: np.ndarray, starts) -> np.ndarray:
        """The closest of the local nearest points of x from the given starts (NaN when every solve
        fails), the starts solved as copies of one problem stacked into one IPOPT call."""
        S = np.array(starts, dtype=float)
        Y = self._stacked_or_single(S, np.repeat(x[None], len(S), axis=0))
        d = np.linalg.norm(Y - x, axis=1)
        if not np.isfinite(d).any():
            return np.full_like(x, np.nan)
        return Y[int(np.argmin(np.where(np.isfinite(d), d, np.inf)))]

    def nearest_point(self, x: np.ndarray) -> np.ndarray:
        """argmin ||y - x|| over y in M: IPOPT from x and from the NEAREST_ANCHORS known points
        of M closest to x; the closest result wins and becomes an anchor itself."""
        anchors = self._anchors
        starts = [x]
        if anchors:
            A = np.array(anchors)
            starts += [A[i] for i in np.argsort(np.linalg.norm(A - x, axis=1))[:NEAREST_ANCHORS]]
        y = self._local_nearest(x, starts)
        if np.all(np.isfinite(y)):
            anchors.append(y)
        return y

    def nearest_points(self, X: np.ndarray) -> np.ndarray:
        """The nearest point of M for every row of X. The K separable problems are stacked
        into one solve per start (the NEAREST_ANCHORS nearest anchors, then x itself: :meth:`_solve`);
        the closest converged result per point wins. A start counts for the points it solved; when
        some point is solved by no start, the points are halved, down to :meth:`nearest_point`."""
        K, n = X.shape
        if K <= STACK_FROM or not self._anchors:
            return np.array([self.nearest_point(x) for x in X])
        if K > STACK_MAX:
            return np.vstack([self.nearest_points(X[i:i + STACK_MAX]) for i in range(0, K, STACK_MAX)])
        A = np.array(self._anchors)
        nearest = np.argsort(np.linalg.norm(A[None] - X[:, None], axis=2), axis=1)[:, :NEAREST_ANCHORS]
        best, best_d = np.full_like(X, np.nan), np.full(K, np.inf)
        for start in [A[nearest[:, j]] for j in range(nearest.shape[1])] + [X]:
            Y = self._solve(start, X)      # NaN rows where this start failed: the other starts still count
            d = np.linalg.norm(Y - X, axis=1)
            better = d < best_d
            best[better], best_d[better] = Y[better], d[better]
        if not np.isfinite(best_d).all():   # every start failed: halve, down to single points
            half = K // 2
            return np.vstack([self.nearest_points(X[:half]), self.nearest_points(X[half:])])
        self._anchors.extend(best[np.all(np.isfinite(best), axis=1)][:: max(1, K // 16)])
        return best

    def equation_strings(self) -> list[str]:
        """The equations of M as sympy strings (printed once: at n = 100 that takes a second)."""
        return list(self._equation_strings)

    @cached_property
    def _equation_strings(self) -> tuple[str, ...]:
        return tuple(sstr_fast(e) for e in self.equations)

    def latex(self) -> str:
        if not self.equations:
            return f"\\mathbb{{R}}^{{{len(self.states)}}}"
        return "\\{x : " + ",\\ ".join(f"{sp.latex(e)} = 0" for e in self.equations) + "\\}"


@dataclass(frozen=True)
class ImplicitManifold(Manifold):
    """M = {x : F(x, a) = 0 where r(x, a) = 0}, F = R(x)^{1/2} grad_bar H|_x^a and a = x^aut(x)
    (Definition 5's DDR for a general H): no closed form in x alone, so M is traced
    numerically; the nearest-point problems carry a as auxiliary variables."""

    model: DiscreteModel | None = None

    @property
    def aux(self) -> int:
        return len(self.states)

    @cached_property
    def _constraints(self) -> ca.Function:
        from phverify.numeric.implicit import implicit_expressions
        assert self.model is not None, "derive_manifold gives an ImplicitManifold its model"
        n = len(self.states)
        y, a = ca.SX.sym("y", n), ca.SX.sym("a", n)
        e = implicit_expressions(self.model, y, a, ca.SX(self.model.m, 1))
        return ca.Function("g", [y, a], [ca.vertcat(e["residual"], e["F"])])

    @cached_property
    def _equation_strings(self) -> tuple[str, ...]:
        return tuple(f"{sp.sstr(e)}  (with a = x^aut(x))" for e in self.equations)

    def latex(self) -> str:
        return ("\\{x : R(x)^{1/2}\\bar\\nabla H|_x^{a} = 0,\\ a = x + h(J(x) - R(x))\\bar\\nabla H|_x^{a}\\}")


def exact_gram(model: DiscreteModel) -> sp.Matrix:
    """F^T F for linear F(x) = Fx x, exactly: with G = diag(s) N the product is N^T diag(s^2) N
    (rational even when the factor has square roots)."""
    L = model.linear
    assert L is not None and model.factor is not None, "exact_gram needs a linear model (it has a factor)"
    if L.gram is not None:
        return L.gram
    scales = model.factor.row_scales
    if L.normal is not None and scales is not None and len(scales) == L.normal.rows:
        return mul_qq(L.normal.T, sp.diag(*[s**2 for s in scales]), L.normal) if L.normal.rows \
            else sp.zeros(model.n, model.n)
    return (L.Fx.T * L.Fx).applyfunc(sp.nsimplify)


def derive_manifold(model: DiscreteModel) -> Manifold:
    states = model.states
    if model.implicit:
        assert model.manifold_map is not None, "callers check that the model has an F"
        return ImplicitManifold(states, tuple(model.manifold_map), None, model=model,
                                notes=("a = x^aut(x) solves the implicit step; M is traced numerically",))
    if model.linear is not None:
        normal, tangent = _linear_normal(model)
        return Manifold(states, tuple(linear_forms(normal, states)), normal, tangent=tangent)
    return _nonlinear_manifold(model)


def _linear_normal(model) -> tuple[sp.Matrix, sp.Matrix | None]:
    """A canonical basis of M's normal space (rows), and a basis of M (columns) when one is known.

    With the scheme's step coordinates x = T w (T = J_-, T^T F^T F T = Q R Q), M = T ker(Q R Q): the
    normal space is the left kernel of that basis, whose entries are small, instead of the row space
    of F = R^{1/2} Q J_-^{-1}, whose entries carry det J_-. Up to EXACT_DENSE_MAX states the basis is
    the RREF (the same subspace, so the same RREF as from F's rows); beyond it the RREF is in general
    dense with long rationals (a 1000-state chain: 150 s), so the basis is the canonical kernel basis
    of (T K)^T itself (identity on its free coordinates: determined by M alone), and T K is M's basis."""
    L = model.linear
    if L.gram_agrees:        # then coordinates and coordinate_gram exist
        kernel = kernel_matrix_qq(L.coordinate_gram)
        if not kernel.cols:                             # M = {0}: every row
            return sp.eye(model.n), None
        basis = mul_qq(L.coordinates, kernel)
        left = kernel_matrix_qq(basis.T)
        if not left.cols:
            return sp.zeros(0, model.n), None
        return (row_basis_qq(left.T), None) if L.dense_is_cheap else (left.T, basis)
    rows = L.normal if L.normal is not None else L.Fx.applyfunc(sp.nsimplify)
    return row_basis_qq(rows), None


def _nonlinear_manifold(model) -> Manifold:
    equations, dropped, undecided = [], [], []
    for component in model.manifold_map:
        numerator, denominator = sp.fraction(sp.factor(sp.together(component)))
        if numerator == 0:
            continue
        kept = []
        for factor in _factors(numerator):
            if _never_zero(factor):
                dropped.append(factor)
            else:
                kept.append(factor)
                if not _polynomial(factor, model.states):
                    undecided.append(factor)
        for factor in _factors(denominator):
            if not _never_zero(factor):
                undecided.append(factor)
        if not kept:   # F_i never vanishes: M is empty
            return Manifold(model.states, (sp.Integer(1),), None, tuple(dropped), tuple(undecided))
        equations.append(sp.Mul(*kept))
    equations = _unique(equations)
    normal = _linear_rows(equations, model.states)
    return Manifold(model.states, tuple(equations), normal, tuple(_unique(dropped)), tuple(_unique(undecided)))


def _factors(expr: sp.Expr) -> list:
    """The distinct non-constant factors of a product (powers reduced to their base)."""
    out = []
    for f in sp.Mul.make_args(sp.factor(expr)):
        base = f.base if f.is_Pow and f.exp.is_positive else f
        if not base.is_number:
            out.append(base)
    return out


def _never_zero(factor: sp.Expr) -> bool:
    e = sp.expand(factor)
    return bool(e.is_positive or e.is_negative or (e.is_number and e != 0))


def _polynomial(expr, states) -> bool:
    return expr.is_polynomial(*states)


def _unique(items):
    out = []
    for item in items:
        if not any(sp.simplify(item - o) == 0 or sp.simplify(item + o) == 0 for o in out):
            out.append(item)
    return out


def _linear_rows(equations, states):
    """Rows of coefficients when every equation is a homogeneous linear form, else None."""
    rows = []
    for e in equations:
        poly = sp.Poly(e, *states) if e.is_polynomial(*states) else None
        if poly is None or poly.total_degree() != 1 or poly.coeff_monomial(1) != 0:
            return None
        rows.append([poly.coeff_monomial(s) for s in states])
    if not rows:
        return sp.zeros(0, len(states))
    return row_basis_qq(sp.Matrix(rows))


def _regular_strict_minima(J: np.ndarray, g: np.ndarray, nz: int) -> np.ndarray:
    """For KKT matrices [[H, A^T], [A, 0]] (H of size nz) and the constraint values g, one per row: is the
    point regular (A of full row rank, and |g| / sigma_min(A), the first-order distance to {g = 0}, at most
    NEWTON_TOL) and a strict local minimum (Z^T H Z positive definite, Z a basis of ker A)? One SVD of A
    per row serves both."""
    H, A = J[:, :nz, :nz], J[:, nz:, :nz]
    ng = A.shape[1]
    if not len(J) or ng > nz:                        # more equations than unknowns: never of full row rank
        return np.zeros(len(J), dtype=bool)
    if ng == 0:
        return np.linalg.eigvalsh(H)[:, 0] > 1e-10
    _, s, Vh = np.linalg.svd(A)                      # s: (rows, ng), descending; Vh: (rows, nz, nz)
    smallest = s[:, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        regular = (smallest > 1e-10 * np.maximum(1.0, s[:, 0])) & (np.linalg.norm(g, axis=1) <= NEWTON_TOL * smallest)
    if ng == nz:
        return regular
    Z = Vh[:, ng:, :].transpose(0, 2, 1)             # (rows, nz, nz - ng): ker A where A has full row rank
    return regular & (np.linalg.eigvalsh(Z.transpose(0, 2, 1) @ H @ Z)[:, 0] > 1e-10)
