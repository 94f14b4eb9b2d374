"""Facts about a Hamiltonian H that need only sympy: is it a quadratic form 1/2 x^T Q x,
and can it be split into a polynomial plus terms c * g(l(x)) of linear forms l (the form
whose discrete gradients exist in closed form, Definition 5 of the paper). Also the
non-smooth functions that rule out the C^2 requirement of Assumption 8.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from phverify.core.errors import UnsupportedError

NON_SMOOTH = (sp.Abs, sp.sign, sp.Piecewise, sp.Min, sp.Max, sp.floor, sp.ceiling, sp.Heaviside)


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



def is_quadratic_form(H: sp.Expr, states) -> sp.Matrix | None:
    """Q when H = 1/2 x^T Q x exactly (Q constant), else None."""
    x = sp.Matrix(states)
    if not H.is_polynomial(*states):
        return None
    Q = sp.hessian(H, states)
    if any(e.free_symbols & set(states) for e in Q) or sp.expand(H - (x.T * Q * x)[0] / 2) != 0:
        return None
    return Q
