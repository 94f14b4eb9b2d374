"""Steady states of the DT-OCP (paper, Proposition 11).

At a steady state x = f(x, u) the energy balance gives l(x, u) = d(x, u) >= 0 (for DDR
d = h||F(x)||^2). The zero-cost steady states form
S = {(x, u) : x = f(x, u), d(x, u) = 0}; for DDR this is Proposition 11's
S = {(x, u) in M x U : B u = -J(x) Q J_-(x)^{-1} x}; M_opt is its projection to x.

Linear: steady pairs are ker [A - I, Bd]; the identity l = d is shown on an exact basis
of that kernel, and S = ker [[A - I, Bd], [W]] (W the PSD dissipation form) has an
exact rational basis. State-dependent DDR: on M, F = 0 implies R Q w = 0, so steady
states in M are exactly those with -J Q w in ran B; this is decided symbolically on a
parametrisation of M when M is a subspace, otherwise on sample points of M.
"""
from __future__ import annotations

import numpy as np
import sympy as sp

from phverify.core.findings import Finding, Status
from phverify.core.qq import columns, kernel_matrix_qq, nullspace_qq
from phverify.properties.spec import PropertySpec, SchemeContext, manifold_of

NAME = "steady_state"
GROUP = "dissipativity"
SAMPLES = 200


def check(ctx: SchemeContext) -> Finding:
    if ctx.model.linear is not None:
        return _rounded(ctx) if ctx.model.rounded else _linear(ctx)
    if ctx.model.implicit:
        return _implicit(ctx)
    return _nonlinear(ctx)


def _implicit(ctx: SchemeContext) -> Finding:
    """Definition 5's DDR: x is a steady state with input u iff x = x^aut(x) + h B u, i.e.
    x - x^aut(x) in ran(hB); on M it costs d = h||F||^2 = 0. Checked at sampled points of M."""
    from phverify.numeric.compile import batch
    from phverify.numeric.implicit import ImplicitCompiledModel
    model, M = ctx.model, manifold_of(ctx)
    B = float(model.step) * np.array(model.system.B, dtype=float)
    rng = ctx.rng(NAME, "samples")
    points = M.project(ctx.region.sample(SAMPLES // 4, rng))
    points = points[np.all(np.isfinite(points), axis=1)]
    if not len(points):
        return Finding(NAME, Status.INCONCLUSIVE, "no point of M was found in V", {"M_opt_nonempty": None})
    compiled = ctx.compiled
    assert isinstance(compiled, ImplicitCompiledModel), "compile_model gives an implicit model its implicit twin"
    gap = points - batch(compiled.aut, points)
    u, *_ = np.linalg.lstsq(B, gap.T, rcond=None)
    ok = np.linalg.norm(B @ u - gap.T, axis=0) <= 1e-8 * (1 + np.linalg.norm(gap, axis=1))
    count = int(ok.sum())
    status = Status.PASSED if count else Status.INCONCLUSIVE
    return Finding(NAME, status, f"{count} of {len(points)} sampled points of M are zero-cost steady states "
                   "(x - x^aut(x) in ran(hB) to 1e-8)" + ("; M_opt is non-empty" if count else
                                                          "; no point of M_opt found"),
                   {"sampled_points": len(points), "zero_cost_points": count, "M_opt_nonempty": bool(count)})


def _linear(ctx: SchemeContext) -> Finding:
    from phverify.core.qq import is_rational_matrix, mul_qq, primitive_columns
    model = ctx.model
    L, n = model.linear, model.n
    assert L is not None, "check() takes this path for a linear model"
    if not L.dense_is_cheap:
        return _in_step_coordinates(ctx)
    steady = sp.Matrix.hstack(L.A - sp.eye(n), L.Bd)
    # ker [A - I, Bd] = ker J_- [A - I, Bd] (J_- invertible, det exact and non-zero): the product has
    # the small entries of J_+ - J_- and J_- Bd where A's carry det J_- as denominator, so the
    # fraction-free kernel is thousands of times cheaper at n = 80
    if L.det_J_minus != 0 and model.J_minus.shape == (n, n) and is_rational_matrix(model.J_minus):
        steady = mul_qq(model.J_minus, steady)
    T = nullspace_qq(steady)
    difference = model.stage_cost_matrix() - (L.W + L.W.T) / 2
    basis_T = columns(T, n + model.m)
    identity = (not T) or all(v == 0 for v in mul_qq(basis_T.T, difference, basis_T))
    # S = ker [[A - I, Bd], [W]] = {T c : W T c = 0}, T a basis of the steady pairs
    S = columns([basis_T * c for c in nullspace_qq(mul_qq(L.W, basis_T))], n + model.m) if T \
        else sp.zeros(n + model.m, 0)
    return _proposition_11(n, len(T), identity, primitive_columns(S))


def _in_step_coordinates(ctx: SchemeContext) -> Finding:
    """Proposition 11 in the step coordinates v = (w, u) (x = X v, x+ = Xn v, y = Y v, d = v^T D v; a
    bijection of (x, u)), without the dense A, Bd, W: the steady pairs are ker(Xn - X), l(v) = h u^T Y v
    is compared with d on an exact basis of them, and the zero-cost steady states are those with
    D v = 0 (W = S^{-T} D S^{-1}, so W z = 0 iff D v = 0). The same three facts as the dense route."""
    from phverify.core.qq import primitive_columns, scaled_product_zz
    model = ctx.model
    L, n, m = model.linear, model.n, model.m
    assert L is not None and L.step is not None, "the step route needs a linear model with step coordinates"
    C = L.step
    basis_T = kernel_matrix_qq(C.Xn - C.X)
    supply = model.step * sp.Matrix.vstack(sp.zeros(n, n + m), C.Y)             # l(v) = v^T supply v
    difference = (supply + supply.T) / 2 - (C.D + C.D.T) / 2
    # the products below are known up to a positive scale, which neither a zero test, a kernel nor
    # primitive columns see
    identity = not basis_T.cols or scaled_product_zz(basis_T.T, difference, basis_T).is_zero_matrix
    kernel = kernel_matrix_qq(scaled_product_zz(C.D, basis_T)) if basis_T.cols else sp.zeros(0, 0)
    V = scaled_product_zz(basis_T, kernel) if kernel.cols else sp.zeros(n + m, 0)
    Z = scaled_product_zz(sp.Matrix.vstack(C.X, sp.zeros(m, n).row_join(sp.eye(m))), V)       # z = (X v, u)
    return _proposition_11(n, basis_T.cols, identity, primitive_columns(Z), C.variable)


BASIS_SHOWN = 8     # the evidence lists the zero-cost basis up to this dimension; the JSON always has it


def _proposition_11(n: int, steady_dim: int, identity: bool, S: sp.Matrix, coordinates: str | None = None) \
        -> Finding:
    """The finding of Proposition 11 from its three exact facts: the steady pairs' dimension, whether
    l = d on them, and the zero-cost steady states S (integer columns (x; u)); ``coordinates`` names
    the step coordinates the facts were decided in (None: the dense matrices)."""
    from phverify.core.modp import exact_rank
    from phverify.core.qq import entry_strings
    flat, rows = entry_strings(S.T), S.rows          # column k of S is flat[k * rows:(k + 1) * rows]
    basis = [{"x": flat[k * rows:k * rows + n], "u": flat[k * rows + n:(k + 1) * rows]} for k in range(S.cols)]
    details = {"steady_state_dim": steady_dim, "zero_cost_basis": basis, "zero_cost_dim": S.cols,
               "M_opt_nonempty": True, "M_opt_dim": exact_rank(S[:n, :]) if S.cols else 0,
               "cost_equals_dissipation": identity}
    if coordinates is not None:
        details["coordinates"] = coordinates
    if not identity:
        where = "exact, in the step coordinates" if coordinates is not None else "exact"
        return Finding(NAME, Status.FAILED, f"l(x, u) differs from the dissipation at a steady state ({where})",
                       details)
    pairs = f"the steady pairs form a subspace of dimension {steady_dim}" + (
        f" (ker(Xn - X) in the step coordinates v = (w, u), {coordinates})" if coordinates is not None else "")
    text = (f"{pairs}; on an exact basis of it l(x, u) equals the dissipated energy (Proposition 11, exact); "
            f"zero-cost steady states S: dimension {S.cols}"
            + (f", basis (x; u) = {[b['x'] + b['u'] for b in basis]}" if 0 < S.cols <= BASIS_SHOWN else
               " (only the origin)" if not S.cols else " (its basis is in the JSON: zero_cost_basis)")
            + "; M_opt contains 0, so it is non-empty")
    return Finding(NAME, Status.PROVED, text, details)


ROUNDING_TOLERANCE = 1e-9      # rounded models: relative size below which a singular value counts as zero


def _kernel(M: np.ndarray) -> np.ndarray:
    """An orthonormal basis (columns) of the numerical kernel of M (ROUNDING_TOLERANCE, relative)."""
    if M.shape[0] == 0:
        return np.eye(M.shape[1])
    _, sv, vt = np.linalg.svd(M)
    rank = int(np.sum(sv > ROUNDING_TOLERANCE * max(1.0, sv.max(initial=0.0))))
    return vt[rank:].T


def _rounded(ctx: SchemeContext) -> Finding:
    """Proposition 11 for a model of float roundings (model.rounded): the same three facts as the exact
    path (steady pairs, l = d on them, the zero-cost steady states) in floating point with a stated
    tolerance, so ``passed`` at best; a gap far above it is ``failed`` at the float steady pair where
    |l - d| is largest (an SVD vector: a steady pair up to rounding)."""
    model = ctx.model
    L, n = model.linear, model.n
    assert L is not None, "check() takes this path for a linear model"
    A, Bd, W = (np.array(M, dtype=float) for M in (L.A, L.Bd, L.W))
    S_cost = np.array(model.stage_cost_matrix(), dtype=float)
    T = _kernel(np.hstack([A - np.eye(n), Bd]))
    gap = T.T @ (S_cost - (W + W.T) / 2) @ T
    scale = max(1.0, float(np.abs(S_cost).max(initial=0.0)), float(np.abs(W).max(initial=0.0)))
    worst = float(np.abs(gap).max(initial=0.0))
    zero_cost = T @ _kernel(W @ T) if T.shape[1] else T
    details = {"steady_state_dim": T.shape[1], "zero_cost_dim": zero_cost.shape[1], "M_opt_nonempty": True,
               "cost_equals_dissipation": worst <= ROUNDING_TOLERANCE * scale, "max_gap": worst,
               "tolerance": ROUNDING_TOLERANCE, "method": "floating point (rounded model)"}
    if worst > ROUNDING_TOLERANCE * scale:
        lam, V = np.linalg.eigh((gap + gap.T) / 2)       # the steady pair where l - d is largest in size
        z = T @ V[:, int(np.argmax(np.abs(lam)))]
        value = float(z @ (S_cost - W) @ z)
        details["counterexample"] = {"x": z[:n].tolist(), "u": z[n:].tolist(), "gap": value}
        if abs(value) <= ROUNDING_TOLERANCE * scale:
            return Finding(NAME, Status.INCONCLUSIVE, f"|l - d| reaches {worst:.3g} on the float steady pairs, "
                           "but at no single pair beyond rounding", details)
        return Finding(NAME, Status.FAILED, f"l(x, u) - d(x, u) = {value:.3g} at the (float, SVD) steady pair "
                       f"(x; u) = {np.round(z, 6).tolist()}, far above rounding", details)
    return Finding(NAME, Status.PASSED,
                   f"the steady pairs form a subspace of dimension {T.shape[1]} (float64 SVD, tolerance "
                   f"{ROUNDING_TOLERANCE:g}); on it |l - d| <= {worst:.2g} (Proposition 11 up to rounding; the "
                   f"matrices are roundings: {model.rounded}); zero-cost steady states: dimension "
                   f"{zero_cost.shape[1]}; M_opt contains 0, so it is non-empty", details)


def _nonlinear(ctx: SchemeContext) -> Finding:
    model, M = ctx.model, manifold_of(ctx)
    system = model.system
    B = system.B
    pinv = (B.T * B).inv() * B.T
    w = _w(model)
    force = -system.J * system.Q * w
    if M.is_subspace and M.tangent_basis:
        params = sp.symbols(f"t1:{len(M.tangent_basis) + 1}", real=True)
        point = sum((t * v for t, v in zip(params, M.tangent_basis)), sp.zeros(model.n, 1))
        on_M = force.xreplace(dict(zip(model.states, point))).applyfunc(sp.cancel)
        residual = ((sp.eye(model.n) - B * pinv) * on_M).applyfunc(sp.cancel)
        u_bar = (pinv * on_M).applyfunc(sp.factor)
        if all(r == 0 for r in residual):
            text = ("every point of M is a steady state of zero cost: on the parametrisation x = "
                    f"{sp.sstr(list(point))} of M, -J Q J_-^(-1) x lies in ran B identically (sympy), with "
                    f"u_bar = {sp.sstr(list(u_bar))}; M_opt = {{x in M : |u_bar(x)| <= u_max}} contains 0, "
                    "so it is non-empty")
            return Finding(NAME, Status.PROVED, text,
                           {"M_opt": "M", "u_bar": sp.sstr(list(u_bar)), "parametrisation": sp.sstr(list(point)),
                            "M_opt_nonempty": True}, [("\\bar u(t)", sp.latex(u_bar))])
    return _sampled_nonlinear(ctx, force, pinv)


def _w(model) -> sp.Matrix:
    """w(x) = J_-(x)^{-1} x, recovered from x_aut = 2w - x in the model's step map."""
    zero_u = {u: 0 for u in model.inputs}
    return ((model.next_state.xreplace(zero_u) + sp.Matrix(model.states)) / 2).applyfunc(sp.cancel)


def _sampled_nonlinear(ctx, force, pinv) -> Finding:
    model, M = ctx.model, manifold_of(ctx)
    B = np.array(model.system.B, dtype=float)
    f = sp.lambdify([model.states], force, "numpy")
    rng = ctx.rng(NAME, "samples")
    points = M.project(ctx.region.sample(SAMPLES, rng))
    points = points[np.all(np.isfinite(points), axis=1)]
    ok = []
    for p in points:
        v = np.array(f(p), dtype=float).ravel()
        u, *_ = np.linalg.lstsq(B, v, rcond=None)
        ok.append(np.linalg.norm(B @ u - v) <= 1e-8 * (1 + np.linalg.norm(v)))
    count = int(np.sum(ok))
    status = Status.PASSED if count else Status.INCONCLUSIVE
    return Finding(NAME, status,
                   f"{count} of {len(points)} sampled points of M are zero-cost steady states (-J Q J_-^(-1) x in "
                   "ran B to 1e-8)" + ("; M_opt is non-empty" if count else "; no point of M_opt found"),
                   {"sampled_points": len(points), "zero_cost_points": count, "M_opt_nonempty": bool(count)})


SPEC = PropertySpec(NAME, GROUP, {None: "Proposition 11 (steady states)"},
                    check, requires=())
