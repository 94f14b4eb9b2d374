"""Difference-and-differential representation, explicit form for quadratic H
(paper, Proposition ``DDR_quadratic_Ham``, with step h; J, R evaluated at x_k).

    w_k = J_-(x_k)^{-1} x_k,   x^aut_{k+1} = J_-^{-1} J_+ x_k = 2 w_k - x_k
    x_{k+1} = x^aut_{k+1} + h B u_k
    Y_k = B^T Q x^aut_{k+1} + (h/2) B^T Q B u_k,   l = h u_k^T Y_k
    H(x_{k+1}) - H(x_k) = h u_k^T Y_k - h || R(x_k)^{1/2} Q w_k ||^2     (eq. DT-pH_energybal)
    F(x) = R(x)^{1/2} Q J_-(x)^{-1} x,   M = {F = 0}                   (Theorem 9)

The identity J_-^{-1} J_+ = 2 J_-^{-1} - I keeps one solve with J_- instead of a
matrix inverse times a matrix. State-dependent J_- is solved through its adjugate
(polynomial entries) divided by det J_-(x), which keeps expressions small.
"""
from __future__ import annotations

import sympy as sp

from phverify.core.discrete import (
    FROM_MATRICES,
    DiscreteModel,
    LinearMaps,
    ddr_coordinates,
    forms_latex,
    input_symbols,
    j_minus_plus,
    latex_map,
    latex_matrix,
    output_latex,
    step_maps,
)
from phverify.core.errors import UnsupportedError
from phverify.core.factor import dissipation_factor
from phverify.core.model import PHSystem
from phverify.core.qq import quadratic_form

NAME = "ddr"
ADJUGATE_MAX_N = 6  # beyond this, solve J_-(x) w = x by LU instead of the adjugate


def supports(system: PHSystem) -> str | None:
    """The DDR applies to every pH system phverify accepts (Definition 5; Proposition 7 when H is quadratic)."""
    return None


def discretize(system: PHSystem, h: sp.Rational, gradient: str = "mean") -> DiscreteModel:
    """Proposition 7's explicit DDR for quadratic H with the mean-value gradient 1/2 Q (v + w);
    otherwise the implicit DDR of Definition 5 (:mod:`phverify.schemes.ddr_general`)."""
    if not system.is_quadratic or gradient not in ("mean", "gonzalez"):   # both are 1/2 Q (v + w) here
        from phverify.schemes.ddr_general import discretize as general
        return general(system, h, gradient, NAME)
    Jm, Jp = j_minus_plus(system, h)
    try:
        factor, factor_problem = dissipation_factor(system), None
    except UnsupportedError as err:   # the balance needs only R; the manifold needs a factor
        factor, factor_problem = None, str(err)
    B, Q, R, n, m = system.B, system.Q, system.R, system.n, system.m
    x, u = system.x, sp.Matrix(input_symbols(m))
    if system.is_linear:   # exact matrices: the expressions are made from them (on first use)
        return _linear_model(system, h, Jm, Jp, factor, factor_problem, _linear_maps(system, h, Jm, Jp, factor))
    det = sp.factor(Jm.det(method="berkowitz"))
    w = (_adjugate(Jm) * x / det) if n <= ADJUGATE_MAX_N else Jm.LUsolve(x)
    w = w.applyfunc(sp.cancel)
    x_aut = 2 * w - x
    output = B.T * Q * x_aut + h / 2 * B.T * Q * B * u
    Qw = Q * w
    dissipation = h * (Qw.T * R * Qw)[0, 0]
    F = (factor.G * Qw).applyfunc(sp.factor) if factor is not None else None
    equations = [
        ("J_-(x)", latex_matrix(Jm)), ("J_+(x)", latex_matrix(Jp)),
        ("\\det J_-(x)", sp.latex(det)),
        ("x^{\\mathrm{aut}}_{k+1} = J_-(x_k)^{-1}J_+(x_k)x_k", latex_matrix(x_aut)),
        ("x_{k+1} = x^{\\mathrm{aut}}_{k+1} + hBu_k,\\ hB", latex_matrix(h * B)),
        ("Y_k = B^\\top Q x^{\\mathrm{aut}}_{k+1} + \\tfrac h2 B^\\top QBu_k", latex_matrix(output)),
        ("\\text{dissipated} = h\\|R(x_k)^{1/2}QJ_-(x_k)^{-1}x_k\\|^2", sp.latex(dissipation) if n <= 4 else
         "\\text{(not shown)}"),
    ] + ([("F(x) = R(x)^{1/2} Q J_-(x)^{-1} x", latex_matrix(F))] if F is not None else [])
    return DiscreteModel(
        scheme=NAME, system=system, step=h, inputs=tuple(u), J_minus=Jm, J_plus=Jp, det_J_minus=det,
        next_state=x_aut + h * B * u, output=output, dissipation=dissipation,
        manifold_map=F, factor=factor, equations=equations, factor_problem=factor_problem)


def _linear_model(system: PHSystem, h, Jm, Jp, factor, factor_problem, linear: LinearMaps) -> DiscreteModel:
    """The linear DDR: the step, dissipation and F made from the exact matrices when first used;
    the output (m forms) and the shown equations now."""
    n, x, u = system.n, system.x, sp.Matrix(input_symbols(system.m))
    z = sp.Matrix.vstack(x, u)
    equations = [
        ("J_-(x)", latex_matrix(Jm)), ("J_+(x)", latex_matrix(Jp)),
        ("\\det J_-(x)", sp.latex(linear.det_J_minus)),
        ("x^{\\mathrm{aut}}_{k+1} = J_-(x_k)^{-1}J_+(x_k)x_k", forms_latex(linear.A, x) if n <= 8
         else latex_map(linear, "A", (n, n))),
        ("x_{k+1} = x^{\\mathrm{aut}}_{k+1} + hBu_k,\\ hB", latex_matrix(h * system.B)),
        ("Y_k = B^\\top Q x^{\\mathrm{aut}}_{k+1} + \\tfrac h2 B^\\top QBu_k", output_latex(linear, z)),
        ("\\text{dissipated} = h\\|R(x_k)^{1/2}QJ_-(x_k)^{-1}x_k\\|^2",
         sp.latex(quadratic_form(linear.W, z)) if n <= 4 else "\\text{(not shown)}"),
    ] + ([("F(x) = R(x)^{1/2} Q J_-(x)^{-1} x", linear.F_latex(x))] if factor is not None else [])
    return DiscreteModel(
        scheme=NAME, system=system, step=h, inputs=tuple(u), J_minus=Jm, J_plus=Jp, det_J_minus=linear.det_J_minus,
        next_state=FROM_MATRICES, output=FROM_MATRICES, dissipation=FROM_MATRICES,
        manifold_map=FROM_MATRICES if factor is not None else None, factor=factor, linear=linear,
        equations=equations, factor_problem=factor_problem)


def _adjugate(M: sp.Matrix) -> sp.Matrix:
    return M.adjugate(method="berkowitz").applyfunc(sp.expand)


def _linear_maps(system: PHSystem, h, Jm, Jp, factor) -> LinearMaps:
    """The linear DDR's maps from its sparse step coordinates (:func:`ddr_coordinates`): the dense
    A = J_-^{-1} J_+ = 2 J_-^{-1} - I, Bd = hB, Cy = B^T Q A, Dy = (h/2) B^T Q B and
    W = h [Q J_-^{-1}, 0]^T R [Q J_-^{-1}, 0] are made from them exactly when asked for."""
    return step_maps(system, ddr_coordinates(system, h, Jm, Jp), Jm, factor)
