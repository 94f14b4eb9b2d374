"""Discrete gradients of a Hamiltonian H (paper, Section 4, before Definition 5):
functions grad_bar H|_v^w with (w - v)^T grad_bar H|_v^w = H(w) - H(v) and
grad_bar H|_v^v = grad H(v).

* ``mean`` — the mean-value (AVF) gradient int_0^1 grad H(v + s(w - v)) ds (the paper's
  constructive form); for H = 1/2 x^T Q x it is 1/2 Q (v + w), the gradient of
  Proposition 7.
* ``gonzalez`` — the midpoint discrete gradient of Gonzalez (1996):
  grad H((v + w)/2) + [H(w) - H(v) - grad H((v + w)/2)^T (w - v)] / ||w - v||^2 (w - v); for a
  quadratic H the bracket vanishes identically, so it is 1/2 Q (v + w) as well.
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

import sympy as sp

from phverify.core.errors import UnsupportedError
from phverify.core.hamiltonian import T, split_hamiltonian

GRADIENTS = ("mean", "coordinate", "gonzalez")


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
        if self.kind == "gonzalez":
            return self._gonzalez(v, w)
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

    def _gonzalez(self, v, w) -> sp.Matrix:
        """grad H(m) + [H(w) - H(v) - grad H(m)^T (w - v)] / ||w - v||^2 (w - v), m = (v + w)/2; the
        bracket is expanded and dropped when it vanishes identically (quadratic H), and the gradient
        at m is used alone when w = v symbolically."""
        x = list(self.states)
        v, w = [sp.sympify(e) for e in v], [sp.sympify(e) for e in w]     # exact: no float from int / 2
        mid = {xi: (vi + wi) / 2 for xi, vi, wi in zip(x, v, w)}
        at_mid = [sp.diff(self.H, xi).xreplace(mid) for xi in x]
        delta = [wi - vi for vi, wi in zip(v, w)]
        squared = sp.expand(sum(d**2 for d in delta))
        bracket = (self.H.xreplace(dict(zip(x, w))) - self.H.xreplace(dict(zip(x, v)))
                   - sum(g * d for g, d in zip(at_mid, delta)))
        if squared == 0 or sp.expand(bracket) == 0:
            return sp.Matrix(at_mid)
        return sp.Matrix([g + bracket / squared * d for g, d in zip(at_mid, delta)])

    def _mean_polynomial(self, i: int, v, w) -> sp.Expr:
        s = sp.Dummy("s")
        grad = sp.diff(self.polynomial, self.states[i])
        path = {x: vi + s * (wi - vi) for x, vi, wi in zip(self.states, v, w)}
        return sp.expand(sp.integrate(sp.expand(grad.xreplace(path)), (s, 0, 1)))


def discrete_gradient(H: sp.Expr, states, kind: str = "mean") -> DiscreteGradient:
    if kind not in GRADIENTS:
        raise UnsupportedError(f"unknown discrete gradient {kind!r}", f"use one of {', '.join(GRADIENTS)}")
    polynomial, terms = split_hamiltonian(H, states)
    return DiscreteGradient(kind, H, tuple(states), polynomial, tuple(terms))
