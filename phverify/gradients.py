"""Discrete gradients of a Hamiltonian H (paper, Section 4, before Definition 5):
functions grad_bar H|_v^w with (w - v)^T grad_bar H|_v^w = H(w) - H(v) and
grad_bar H|_v^v = grad H(v).

* ``mean`` — the mean-value (AVF) gradient int_0^1 grad H(v + s(w - v)) ds (the paper's
  constructive form); for H = 1/2 x^T Q x it is 1/2 Q (v + w), the gradient of
  Proposition 7.
* ``coordinate`` — the paper's displayed definition: the i-th entry is the difference
  quotient in x_i with the earlier coordinates at v and the later ones at w,
  [H(v_<i, w_i, w_>i) - H(v_<i, v_i, w_>i)] / (w_i - v_i). For a non-diagonal quadratic H it
  differs from 1/2 Q (v + w).

H must be a polynomial plus terms c * g(l(x)) with g a smooth function of one argument
and l a linear form of the states (cos q, log cosh(phi), exp(x1 - x2), ...). Polynomial
parts are divided exactly (no singularity at w_i = v_i); each g-term contributes a
divided difference (g(t) - g(s)) / (t - s), written so in the symbolic form (for proofs)
and evaluated numerically as g'((s + t)/2) + g'''((s + t)/2)(t - s)^2 / 24 when
|t - s| is tiny, so that no NaN appears as w -> v.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import sympy as sp

from .errors import UnsupportedError

GRADIENTS = ("mean", "coordinate")
NEAR_DIAGONAL = 1e-4     # |t - s| below this: the Taylor form of the divided difference (error ~ |t - s|^4)


@dataclass(frozen=True)
class Term:
    """c * g(l(x)) with l(x) = coeffs . x (g a sympy expression in the dummy ``t``)."""

    coeff: sp.Expr
    g: sp.Expr
    coeffs: tuple


T = sp.Dummy("t", real=True)


def split_hamiltonian(H: sp.Expr, states) -> tuple[sp.Expr, list[Term]]:
    """H = polynomial + sum of Terms, or UnsupportedError naming the term."""
    polynomial, terms = sp.Integer(0), []
    for term in sp.Add.make_args(sp.expand(H)):
        if term.is_polynomial(*states):
            polynomial += term
            continue
        terms.append(_as_function_of_linear_form(term, states))
    return polynomial, terms


def _as_function_of_linear_form(term: sp.Expr, states) -> Term:
    coeff, rest = term.as_independent(*states, as_Add=False)
    candidates = {a for f in rest.atoms(sp.Function, sp.Pow) for a in f.args if a.free_symbols & set(states)}
    for arg in sorted(candidates, key=sp.default_sort_key):
        poly = sp.Poly(arg, *states) if arg.is_polynomial(*states) else None
        if poly is None or poly.total_degree() != 1:
            continue
        coeffs = tuple(poly.coeff_monomial(s) for s in states)
        offset = poly.coeff_monomial(1)
        pivot = next(i for i, c in enumerate(coeffs) if c != 0)
        # substitute the pivot state so that arg becomes t; the term must then be free of states
        solved = (T - offset - sum(c * s for i, (c, s) in enumerate(zip(coeffs, states)) if i != pivot)) / coeffs[pivot]
        g = sp.simplify(rest.subs(states[pivot], solved))
        if not (g.free_symbols & set(states)):
            return Term(coeff, g, coeffs)
    raise UnsupportedError(f"the term {term} of H is neither polynomial nor a function of one linear form of the "
                           "states", "write H as a polynomial plus terms g(l(x)) such as cos(q) or log(cosh(phi))")


def _linear(coeffs, x) -> sp.Expr:
    return sum((c * xi for c, xi in zip(coeffs, x)), sp.Integer(0))


def divided_difference(g: sp.Expr, s: sp.Expr, t: sp.Expr) -> sp.Expr:
    """(g(t) - g(s)) / (t - s), symbolically (its removable singularity is handled numerically);
    g'(s) when t and s are the same expression (e.g. a coordinate the input does not move)."""
    if sp.expand(t - s) == 0:
        return sp.diff(g, T).subs(T, s)
    return (g.subs(T, t) - g.subs(T, s)) / (t - s)


def _poly_quotient(numerator: sp.Expr, difference: sp.Expr) -> sp.Expr:
    """numerator / difference for a polynomial numerator that vanishes where difference = 0
    (exact polynomial division: the quotient has no denominator left)."""
    q = sp.cancel(sp.expand(numerator) / sp.expand(difference))
    if not q.is_polynomial(*q.free_symbols):
        raise ArithmeticError(f"inexact division of {numerator} by {difference}")
    return sp.expand(q)


@dataclass(frozen=True)
class DiscreteGradient:
    """grad_bar H|_v^w for one Hamiltonian and one choice of gradient."""

    kind: str
    H: sp.Expr
    states: tuple
    polynomial: sp.Expr
    terms: tuple

    def symbolic(self, v, w) -> sp.Matrix:
        """The gradient as sympy expressions in the symbols v, w (divided differences unevaluated)."""
        v, w = list(v), list(w)
        n = len(self.states)
        out = []
        for i in range(n):
            if self.kind == "mean":
                entry = self._mean_polynomial(i, v, w)
            else:
                before = dict(zip(self.states, v[:i] + [w[i]] + w[i + 1:]))
                after = dict(zip(self.states, v[:i] + [v[i]] + w[i + 1:]))
                if sp.expand(w[i] - v[i]) == 0:      # the limit: the partial derivative at that point
                    entry = sp.diff(self.polynomial, self.states[i]).xreplace(after)
                else:
                    entry = _poly_quotient(self.polynomial.xreplace(before) - self.polynomial.xreplace(after),
                                           w[i] - v[i])
            for term in self.terms:
                c_i = term.coeffs[i]
                if c_i == 0:
                    continue
                if self.kind == "mean":
                    s, t = _linear(term.coeffs, v), _linear(term.coeffs, w)
                else:
                    s = _linear(term.coeffs, v[:i] + [v[i]] + w[i + 1:])
                    t = _linear(term.coeffs, v[:i] + [w[i]] + w[i + 1:])
                entry += term.coeff * c_i * divided_difference(term.g, s, t)
            out.append(entry)
        return sp.Matrix(out)

    def _mean_polynomial(self, i: int, v, w) -> sp.Expr:
        s = sp.Dummy("s")
        grad = sp.diff(self.polynomial, self.states[i])
        path = {x: vi + s * (wi - vi) for x, vi, wi in zip(self.states, v, w)}
        return sp.expand(sp.integrate(sp.expand(grad.xreplace(path)), (s, 0, 1)))

    def casadi(self, v: ca.SX, w: ca.SX) -> ca.SX:
        """The gradient as CasADi expressions, finite at w = v (the compiled :attr:`casadi_function`
        applied to v, w: an SX Function called on SX arguments is inlined)."""
        return self.casadi_function(v, w)

    @cached_property
    def casadi_function(self) -> ca.Function:
        """(v, w) -> grad_bar H|_v^w, built once per gradient (the polynomial part is integrated
        or divided by sympy, which is the slow step)."""
        from .numeric import to_casadi
        n = len(self.states)
        v, w = ca.SX.sym("v", n), ca.SX.sym("w", n)
        V, W = sp.symbols(f"v1:{n + 1}", real=True), sp.symbols(f"w1:{n + 1}", real=True)
        poly_only = DiscreteGradient(self.kind, self.polynomial, self.states, self.polynomial, ())
        base = to_casadi(list(poly_only.symbolic(V, W)), list(V) + list(W), [v[i] for i in range(n)] +
                         [w[i] for i in range(n)])
        entries = [base[i] for i in range(n)]
        for term in self.terms:
            dd = _casadi_divided_difference(term.g)
            for i in range(n):
                c_i = term.coeffs[i]
                if c_i == 0:
                    continue
                if self.kind == "mean":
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
    from .numeric import to_casadi
    t = ca.SX.sym("t")
    g0, g1, g3 = (to_casadi([sp.diff(g, T, k)], [T], [t]) for k in (0, 1, 3))
    G0, G1, G3 = (ca.Function(f"g{k}", [t], [e]) for k, e in ((0, g0), (1, g1), (3, g3)))

    def dd(a, b):
        d, m = b - a, (a + b) / 2
        safe = ca.if_else(ca.fabs(d) > NEAR_DIAGONAL, d, 1)
        return ca.if_else(ca.fabs(d) > NEAR_DIAGONAL, (G0(b) - G0(a)) / safe, G1(m) + G3(m) * d**2 / 24)
    return dd


def discrete_gradient(H: sp.Expr, states, kind: str = "mean") -> DiscreteGradient:
    if kind not in GRADIENTS:
        raise UnsupportedError(f"unknown discrete gradient {kind!r}", f"use one of {', '.join(GRADIENTS)}")
    polynomial, terms = split_hamiltonian(H, states)
    return DiscreteGradient(kind, H, tuple(states), polynomial, tuple(terms))


def is_quadratic_form(H: sp.Expr, states) -> sp.Matrix | None:
    """Q when H = 1/2 x^T Q x exactly (Q constant), else None."""
    x = sp.Matrix(states)
    if not H.is_polynomial(*states):
        return None
    Q = sp.hessian(H, states)
    if any(e.free_symbols & set(states) for e in Q) or sp.expand(H - (x.T * Q * x)[0] / 2) != 0:
        return None
    return Q
