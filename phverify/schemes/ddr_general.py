"""The DDR of Definition 5 for any smooth Hamiltonian (paper, eq. ddr_Z, with step h):

    x^aut_{k+1} = x_k + h (J(x_k) - R(x_k)) grad_bar H|_{x_k}^{x^aut_{k+1}}      (implicit)
    x_{k+1} = x^aut_{k+1} + h B u_k
    Y_k = B^T grad_bar H|_{x^aut_{k+1}}^{x_{k+1}},   l = h u_k^T Y_k
    H(x_{k+1}) - H(x_k) = h u_k^T Y_k - h grad_bar^T R(x_k) grad_bar,  grad_bar = grad_bar H|_{x_k}^{x^aut}
    F(x) = R(x)^{1/2} grad_bar H|_x^{x^aut(x)},   M = {F = 0}

The model carries the autonomous state a = x^aut as its own symbols: the step residual
r(x, a) = a - x - h (J(x) - R(x)) grad_bar H|_x^a = 0, the next state a + h B u, the output
and stage cost in (a, u), the dissipation and F in (x, a). For H = 1/2 x^T Q x with the
mean-value gradient the residual is J_-(x) a - J_+(x) x, whose solution is Proposition 7's
explicit DDR (phverify uses that explicit form then, see :mod:`phverify.schemes.ddr`).
"""
from __future__ import annotations

import sympy as sp

from phverify.core.discrete import DiscreteModel, input_symbols, latex_matrix
from phverify.core.errors import UnsupportedError
from phverify.core.factor import dissipation_factor
from phverify.core.model import PHSystem
from phverify.schemes.gradients import discrete_gradient


def _gradient_label(system: PHSystem, gradient: str) -> str:
    """The report's line naming the discrete gradient (and when it is not Proposition 7's)."""
    if gradient == "mean":
        return "\\text{discrete gradient: mean value (AVF), } \\int_0^1 \\nabla H(v + s(w - v))\\,ds"
    text = "\\text{discrete gradient: coordinate increments (the paper's definition before Definition 5)}"
    if system.Q is not None and not system.Q.is_diagonal():   # system.is_quadratic
        text += ("\\ \\text{— for this non-diagonal Q it differs from } \\tfrac12 Q(v + w)"
                 "\\text{, so the model is not Proposition 7's explicit DDR}")
    return text


def aut_symbols(n: int) -> tuple:
    return tuple(sp.Symbol(f"a{i + 1}", real=True) for i in range(n))


def discretize(system: PHSystem, h: sp.Rational, gradient: str = "mean", name: str = "ddr") -> DiscreteModel:
    n, m = system.n, system.m
    x, a = system.x, sp.Matrix(aut_symbols(n))
    u = sp.Matrix(input_symbols(m))
    grad = discrete_gradient(system.H, system.states, gradient)
    K = system.J - system.R
    g_aut = grad.symbolic(list(x), list(a))                  # grad_bar H|_x^a
    residual = a - x - h * K * g_aut
    x_next = a + h * system.B * u
    g_input = grad.symbolic(list(a), list(x_next))           # grad_bar H|_a^{a + hBu}
    output = system.B.T * g_input
    dissipation = h * (g_aut.T * system.R * g_aut)[0, 0]
    try:
        factor, factor_problem = dissipation_factor(system), None
    except UnsupportedError as err:
        factor, factor_problem = None, str(err)
    F = factor.G * g_aut if factor is not None else None
    equations = [(_gradient_label(system, gradient), ""),
        ("\\bar\\nabla H|_{x}^{a}", latex_matrix(g_aut, 4)),
        ("x^{\\mathrm{aut}}_{k+1} = a:\\ a - x_k - h(J(x_k) - R(x_k))\\bar\\nabla H|_{x_k}^{a}", "0"),
        ("x_{k+1} = a + hBu_k,\\ hB", latex_matrix(h * system.B)),
        ("Y_k = B^\\top \\bar\\nabla H|_{a}^{x_{k+1}}", latex_matrix(output, 4)),
        ("\\text{dissipated} = h\\,\\bar\\nabla H^\\top R(x_k) \\bar\\nabla H", sp.latex(dissipation) if n <= 2
         else "\\text{(not shown)}"),
    ]
    return DiscreteModel(
        scheme=name, system=system, step=h, inputs=tuple(u), J_minus=None, J_plus=None, det_J_minus=None,
        next_state=x_next, output=output, dissipation=dissipation, manifold_map=F, factor=factor,
        equations=equations, factor_problem=factor_problem, aut=tuple(a), residual=residual, gradient=grad)
