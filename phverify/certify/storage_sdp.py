"""Other quadratic storage functions: a semidefinite search, certified in exact arithmetic.

Setting (Definition 2 with a quadratic storage S(x) = 1/2 x^T P x, P >= 0, and alpha = c^2 dist^2):
a linear scheme x+ = A x + Bd u with supplied energy l(z) = z^T L z, z = (x, u), is strictly
dissipative w.r.t. M = ker N with storage S iff

    LMI(P, g) = L - 1/2 [A Bd]^T P [A Bd] + 1/2 diag(P, 0) - g diag(Pi, 0) >= 0,   g = c^2 > 0,

Pi the orthogonal projector onto ran N^T. L comes from the energy balance the scheme proves:
L = W + 1/2 [A Bd]^T Q [A Bd] - 1/2 diag(Q, 0) (W: dissipation form, H = 1/2 x^T Q x), so the
storage H (P = Q) gives LMI(Q, g) = W - g diag(Pi, 0), the exact decision of
:mod:`phverify.certify.linear_decision`.

The search maximises g over (P, g) with cvxpy and an open-source conic solver (Clarabel, else SCS;
the optional extra ``phverify[sdp]``). A numerical optimum is not a proof, so every candidate is
re-checked exactly: P is rounded to rationals (continued fractions at growing denominators, and
Q itself), g to a rational just below the optimum, and P >= 0 and LMI(P, g) >= 0 are verified by an
exact LDL^T over QQ. Rational scheme matrices (DDR, midpoint) make that a proof (``certified``);
the exact scheme's float matrices are converted exactly, so the check is exact for the rounded
matrices only (``passed``). When the optimum is g ~ 0 no quadratic storage gives c > 0 as far as
the solver can tell: ``none-found`` (numerical evidence, not a proof; for the midpoint with
ran B not in M, Proposition 4 proves it for every storage function).
"""
from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import sympy as sp

from phverify.core.qq import ldl_psd

G_CAP = 1e6               # g <= G_CAP keeps the SDP bounded when M is (nearly) the whole space
G_ZERO = 1e-6             # an optimum g below this (relative to the data's scale) counts as 0
G_PROBE = 1e-3            # then: is g = G_PROBE (relative) reachable at all? (a feasibility problem)
DENOMINATORS = (10, 100, 10**3, 10**4, 10**6, 10**8)
SHRINK = (0, Fraction(1, 10**6), Fraction(1, 10**3), Fraction(1, 10), Fraction(1, 2))
CENTRED = (Fraction(9, 10), Fraction(1, 2))   # re-solves at these fractions of the optimum, with a margin


@dataclass(frozen=True)
class StorageSearch:
    """``status``: certified (exact proof), passed (exact check of float-derived data), none-found,
    inconclusive (an SDP optimum g > 0 no rounding of which passed the exact check), unavailable."""

    status: str
    evidence: str
    g_sdp: float | None = None
    c2_certified: object = None
    P: sp.Matrix | None = None
    solver: str | None = None

    def to_json(self) -> dict:
        return {"status": self.status, "evidence": self.evidence, "c2_sdp": self.g_sdp,
                "c2_certified": None if self.c2_certified is None else str(self.c2_certified),
                "c_certified": None if self.c2_certified is None else float(sp.sqrt(self.c2_certified)),
                "P": None if self.P is None else [[str(v) for v in self.P.row(i)] for i in range(self.P.rows)],
                "solver": self.solver}


def lmi_data(model) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix, bool]:
    """(L, [A Bd], Q, exact) of a linear DiscreteModel or a ZOHModel, as rational matrices
    (floats converted exactly; ``exact`` says whether the model itself was rational)."""
    if getattr(model, "linear", None) is not None:
        lin, Q = model.linear, model.system.Q
        AB = sp.Matrix.hstack(lin.A, lin.Bd)
        W = lin.W
        exact = True
    else:
        AB = _rational(np.hstack([model.Ad, model.Bd]))
        W, Q = _rational(model.W), _rational(model.Q)
        exact = False
    m = model.m
    L = W + AB.T * Q * AB / 2 - sp.diag(Q, sp.zeros(m, m)) / 2
    return (L + L.T) / 2, AB, Q, exact


def _rational(a: np.ndarray) -> sp.Matrix:
    a = np.atleast_2d(np.asarray(a, dtype=float))
    return sp.Matrix(a.shape[0], a.shape[1], [sp.Rational(Fraction(float(v))) for v in a.ravel()])


def lmi(L, AB, P, g, Pi, n: int, m: int) -> sp.Matrix:
    """LMI(P, g) of the module docstring, exactly."""
    big = sp.diag(P, sp.zeros(m, m)) / 2 - g * sp.diag(Pi, sp.zeros(m, m))
    return L - AB.T * P * AB / 2 + big


def search(model, normal) -> StorageSearch:
    """Maximise c^2 over quadratic storages S = 1/2 x^T P x w.r.t. M = ker ``normal`` (rational rows)."""
    try:
        import cvxpy as cp
    except ImportError:
        return StorageSearch("unavailable", 'the SDP search needs cvxpy: pip install "phverify[sdp]"')
    n, m = model.n, model.m
    N = sp.Matrix(np.asarray(normal).tolist() if isinstance(normal, np.ndarray) else normal) \
        if normal is not None and len(normal) else sp.zeros(0, n)
    if N.rows == 0:
        return StorageSearch("none-found", "M is the whole space: dist(x, M) = 0, there is nothing strict to find")
    if not all(v.is_Rational for v in N):     # float rows (the exact scheme's ker S): converted exactly
        N = _rational(np.array(N.tolist(), dtype=float))
    L, AB, Q, exact = lmi_data(model)
    Pi = N.T * (N * N.T).inv() * N
    Lf, ABf, Pif = (np.array(M.evalf(17).tolist(), dtype=float) for M in (L, AB, Pi))
    scale = max(float(np.abs(Lf).max()), 1e-300)   # the LMI is solved for (P, g) / scale: entries of order 1
    E = np.zeros((n + m, n))
    E[:n, :n] = np.eye(n)

    def lmi_expression(P, g):
        expr = Lf / scale - ABf.T @ P @ ABf / 2 + E @ P @ E.T / 2 - g * (E @ Pif @ E.T)
        return (expr + expr.T) / 2

    P, g = cp.Variable((n, n), symmetric=True), cp.Variable()
    problem = cp.Problem(cp.Maximize(g), [lmi_expression(P, g) >> 0, P >> 0, g <= G_CAP / scale])
    solver = _solve(problem, cp)
    g_opt = None if solver is None or g.value is None else float(g.value) * scale
    if g_opt is not None and g_opt > G_ZERO * scale:
        centred = _centred(cp, lmi_expression, n, g_opt / scale)
        candidates = [np.asarray(P.value) * scale] + [Pc * scale for Pc in centred]
        found = _certify(L, AB, Q, Pi, n, m, candidates, g_opt, exact, solver)
        if found.status != "inconclusive":
            return found
        probe = _probe(cp, lmi_expression, n, scale, None, solver)    # an inaccurate optimum? said, not decided
        return StorageSearch("inconclusive", f"{found.evidence}; then {probe.evidence}",
                             g_sdp=g_opt, solver=solver)
    return _probe(cp, lmi_expression, n, scale, g_opt, solver)


def _probe(cp, lmi_expression, n: int, scale: float, g_opt, solver) -> StorageSearch:
    """No usable optimum with g > 0 (g ~ 0, or the solver broke down on a problem without a strictly
    feasible point): ask whether any P reaches g = G_PROBE * scale; an infeasibility certificate of
    the conic solver is the evidence that none does."""
    g0 = G_PROBE * scale
    P = cp.Variable((n, n), symmetric=True)
    problem = cp.Problem(cp.Minimize(0), [lmi_expression(P, G_PROBE) >> 0, P >> 0])
    status = None
    for name in ("CLARABEL", "SCS"):
        if name not in cp.installed_solvers():
            continue
        if not _quietly(problem, name):
            continue
        status = problem.status
        if status in ("infeasible", "optimal", "optimal_inaccurate", "infeasible_inaccurate"):
            solver = name
            break
    if g_opt is None:
        before = ""
    elif g_opt < -G_ZERO * scale:
        before = f"the SDP's optimum c^2 = {g_opt:.3g} is not credible (c^2 = 0 with P = Q is always feasible); "
    else:
        before = f"the SDP's optimum c^2 = {g_opt:.3g} is ~0; "
    if status in ("infeasible", "infeasible_inaccurate"):
        return StorageSearch("none-found", f"SDP ({solver}): {before}no quadratic storage P >= 0 reaches "
                             f"c^2 = {g0:.3g} "
                             "(the solver's certificate of infeasibility"
                             f"{', inaccurate' if 'inacc' in status else ''}); "
                             "numerical evidence, not a proof", g_sdp=g_opt, solver=solver)
    return StorageSearch("inconclusive", f"SDP: {before}the feasibility probe at c^2 = {g0:.3g} ended {status}",
                         g_sdp=g_opt, solver=solver)


def _centred(cp, lmi_expression, n: int, g_scaled: float) -> list:
    """P's strictly inside the feasible set: at g = f g_opt, maximise the margin t of
    LMI(P, g) >= t I and P >= t I, so that rounding P keeps both positive semidefinite."""
    out = []
    for f in CENTRED:
        P, t = cp.Variable((n, n), symmetric=True), cp.Variable()
        expr = lmi_expression(P, float(f) * g_scaled)
        size = expr.shape[0]
        problem = cp.Problem(cp.Maximize(t), [expr >> t * np.eye(size), P >> t * np.eye(n), t <= 1])
        if _solve(problem, cp) and P.value is not None:
            out.append(np.asarray(P.value))
    return out


def _quietly(problem, solver: str) -> bool:
    """Solve without cvxpy's 'may be inaccurate' warnings (the status says so, and nothing inexact is
    reported without the exact re-check); False when the solver broke down. Clarabel reports some
    breakdowns as a Rust panic, which Python raises as a BaseException, not as cvxpy's SolverError."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        try:
            problem.solve(solver=solver)
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException:
            return False
    return True


def _solve(problem, cp) -> str | None:
    for name in ("CLARABEL", "SCS"):
        if name in cp.installed_solvers():
            if not _quietly(problem, name):
                continue
            if problem.status in ("optimal", "optimal_inaccurate"):
                return name
    return None


def _certify(L, AB, Q, Pi, n, m, floats: list, g_opt, exact, solver) -> StorageSearch:
    """The largest g = g_opt (1 - s) (s in SHRINK; s = 0: the optimum's simplest nearby rationals)
    and the first rational P (Q, then roundings of the SDP's P's) for which P >= 0 and
    LMI(P, g) >= 0 hold exactly."""
    candidates = [Q]
    for P_float in floats:
        P_float = (P_float + P_float.T) / 2
        candidates += [sp.Matrix(n, n, [sp.Rational(Fraction(float(v)).limit_denominator(d)) for v in P_float.ravel()])
                       for d in DENOMINATORS]
    g_rational = Fraction(g_opt)
    trials = [sp.Rational(g_rational.limit_denominator(d)) for d in (100, 10**4)] + \
        [sp.Rational((g_rational * (1 - s)).limit_denominator(10**12)) for s in SHRINK[1:]]
    for g in trials:
        if g <= 0:
            continue
        for P in candidates:
            P = (P + P.T) / 2
            if ldl_psd(P).psd and ldl_psd(lmi(L, AB, P, g, Pi, n, m)).psd:
                which = "the Hamiltonian's Q" if P == Q else "a rational rounding of the SDP's P"
                status = "certified" if exact else "passed"
                how = ("exact LDL^T over QQ" if exact else
                       "exact LDL^T over QQ of the float zero-order-hold matrices, converted exactly")
                verb = "certified" if exact else "checked"
                return StorageSearch(status, f"SDP ({solver}) optimum c^2 = {g_opt:.6g}; {verb} c^2 = {g} with P = "
                                     f"{which}: P >= 0 and LMI(P, c^2) >= 0 by {how}", g_sdp=g_opt, c2_certified=g,
                                     P=P, solver=solver)
    return StorageSearch("inconclusive", f"SDP ({solver}) optimum c^2 = {g_opt:.6g}, but no rational rounding of its P "
                         "passed the exact check (the LMI stays singular at every feasible P when M carries "
                         "zero-dissipation motions, so a rounded P can leave the cone)", g_sdp=g_opt, solver=solver)
