"""The discrete gradients of :mod:`phverify.schemes.gradients` as CasADi functions,
finite on the diagonal w = v: each divided difference (g(t) - g(s)) / (t - s) is evaluated
as g'((s + t)/2) + g'''((s + t)/2)(t - s)^2 / 24 when |t - s| is tiny, so that no NaN
appears as w -> v (the error of that form is ~ |t - s|^4)."""
from __future__ import annotations

import casadi as ca
import sympy as sp

from phverify.core.cache import RUN_CACHE
from phverify.core.hamiltonian import T
from phverify.numeric.compile import to_casadi
from phverify.schemes.gradients import DiscreteGradient

NEAR_DIAGONAL = 1e-4     # |t - s| below this: the Taylor form of the divided difference (error ~ |t - s|^4)


def casadi_gradient(grad: DiscreteGradient) -> ca.Function:
    """(v, w) -> grad_bar H|_v^w, built once per gradient (the polynomial part is integrated
    or divided by sympy, which is the slow step). An SX Function called on SX arguments is
    inlined, so ``casadi_gradient(grad)(x, a)`` builds expressions."""
    return RUN_CACHE.gradients.get(grad, _build)


GONZALEZ_NEAR_DIAGONAL = 5e-6   # ||w - v|| below this: the Gonzalez bracket (O(||w - v||^3)) is dropped


def _gonzalez(grad: DiscreteGradient) -> ca.Function:
    """grad H(m) + [H(w) - H(v) - grad H(m)^T d] / ||d||^2 d, d = w - v, m = (v + w)/2. Near the
    diagonal the bracket is O(||d||^3), so the correction is O(||d||^2) and is dropped below
    GONZALEZ_NEAR_DIAGONAL, where it is smaller than the round-off of the bracket itself."""
    n = len(grad.states)
    v, w, x = ca.SX.sym("v", n), ca.SX.sym("w", n), ca.SX.sym("x", n)
    H = to_casadi([grad.H], list(grad.states), [x[i] for i in range(n)])[0]
    Hf = ca.Function("H", [x], [H])
    gradient = ca.Function("dH", [x], [ca.gradient(H, x)])
    d, m = w - v, (v + w) / 2
    squared = ca.dot(d, d)
    near = squared < GONZALEZ_NEAR_DIAGONAL**2
    bracket = Hf(w) - Hf(v) - ca.dot(gradient(m), d)
    correction = ca.if_else(near, 0, bracket / ca.if_else(near, 1, squared))
    return ca.Function("grad_bar", [v, w], [gradient(m) + correction * d])


def _build(grad: DiscreteGradient) -> ca.Function:
    if grad.kind == "gonzalez":
        return _gonzalez(grad)
    n = len(grad.states)
    v, w = ca.SX.sym("v", n), ca.SX.sym("w", n)
    V, W = sp.symbols(f"v1:{n + 1}", real=True), sp.symbols(f"w1:{n + 1}", real=True)
    poly_only = DiscreteGradient(grad.kind, grad.polynomial, grad.states, grad.polynomial, ())
    base = to_casadi(list(poly_only.symbolic(V, W)), list(V) + list(W), [v[i] for i in range(n)] +
                     [w[i] for i in range(n)])
    entries = [base[i] for i in range(n)]
    for term in grad.terms:
        dd = _casadi_divided_difference(term.g)
        for i in range(n):
            c_i = term.coeffs[i]
            if c_i == 0:
                continue
            if grad.kind == "mean":
                a, b = _lin_ca(term.coeffs, [v[k] for k in range(n)]), _lin_ca(term.coeffs, [w[k] for k in range(n)])
            else:
                mixed_s = [v[k] for k in range(i + 1)] + [w[k] for k in range(i + 1, n)]
                mixed_t = [v[k] for k in range(i)] + [w[k] for k in range(i, n)]
                a, b = _lin_ca(term.coeffs, mixed_s), _lin_ca(term.coeffs, mixed_t)
            entries[i] = entries[i] + float(term.coeff * c_i) * dd(a, b)
    return ca.Function("grad_bar", [v, w], [ca.vertcat(*entries)])


def _lin_ca(coeffs, x):
    return sum((float(c) * xi for c, xi in zip(coeffs, x) if c != 0), ca.SX(0))


def _casadi_divided_difference(g: sp.Expr):
    t = ca.SX.sym("t")
    g0, g1, g3 = (to_casadi([sp.diff(g, T, k)], [T], [t]) for k in (0, 1, 3))
    G0, G1, G3 = (ca.Function(f"g{k}", [t], [e]) for k, e in ((0, g0), (1, g1), (3, g3)))

    def dd(a, b):
        d, m = b - a, (a + b) / 2
        safe = ca.if_else(ca.fabs(d) > NEAR_DIAGONAL, d, 1)
        return ca.if_else(ca.fabs(d) > NEAR_DIAGONAL, (G0(b) - G0(a)) / safe, G1(m) + G3(m) * d**2 / 24)
    return dd
