"""Implicit midpoint rule for linear pH systems (paper, eq. ``midpoint``, with step h).

    J_- x_{k+1} = J_+ x_k + h B u_k
    y_k = 1/2 B^T Q J_-^{-1} (2 x_k + h B u_k),   l = h u_k^T y_k
    H(x_{k+1}) - H(x_k) = h u_k^T y_k - (h/4) || R^{1/2} Q J_-^{-1} (2 x_k + h B u_k) ||^2
    M = ker R^{1/2} Q J_-^{-1}                                     (Proposition 4)
"""
from __future__ import annotations

import sympy as sp

from phverify.core.discrete import (
    FROM_MATRICES,
    DiscreteModel,
    input_symbols,
    j_minus_plus,
    latex_map,
    latex_matrix,
    midpoint_coordinates,
    output_latex,
    step_maps,
)
from phverify.core.errors import UnsupportedError
from phverify.core.factor import dissipation_factor
from phverify.core.model import PHSystem

NAME = "midpoint"


def supports(system: PHSystem) -> str | None:
    """None when the implicit midpoint rule of Section 3 applies, else the reason."""
    if not system.is_quadratic:
        return "the implicit midpoint rule of the paper (Section 3) is defined for quadratic H = 1/2 x^T Q x"
    if not system.is_linear:
        return "the implicit midpoint rule of the paper (Section 3) is defined for constant J and R"
    return None


def discretize(system: PHSystem, h: sp.Rational, gradient: str = "mean") -> DiscreteModel:
    reason = supports(system)
    if reason:
        raise UnsupportedError(reason, "analyse this system with the DDR scheme")
    if not system.is_linear:
        raise UnsupportedError("the implicit midpoint rule of the paper (Section 3) is defined for constant J and R",
                               "use --scheme ddr for state-dependent J(x), R(x)")
    Jm, Jp = j_minus_plus(system, h)
    n, m = system.n, system.m
    factor = dissipation_factor(system)
    # A = J_-^{-1} J_+, Bd = h J_-^{-1} B, Cy = B^T Q J_-^{-1}, Dy = (h/2) Cy B and
    # W = (h/4) P^T R P with P = Q J_-^{-1} [2I, hB], made from the step coordinates when asked for
    linear = step_maps(system, midpoint_coordinates(system, h, Jm, Jp), Jm, factor)
    x, u = system.x, sp.Matrix(input_symbols(m))
    z = sp.Matrix.vstack(x, u)
    equations = [
        ("J_-", latex_matrix(Jm)), ("J_+", latex_matrix(Jp)),
        ("x_{k+1} = J_-^{-1} J_+ x_k + h J_-^{-1} B u_k,\\ J_-^{-1}J_+", latex_map(linear, "A", (n, n))),
        ("h J_-^{-1} B", latex_map(linear, "Bd", (n, m))),
        ("y_k = \\tfrac12 B^\\top Q J_-^{-1}(2x_k + hBu_k)", output_latex(linear, z)),
        ("\\text{dissipated} = \\tfrac{h}{4}\\|R^{1/2}QJ_-^{-1}(2x_k+hBu_k)\\|^2",
         "z^\\top W z,\\ W = " + latex_map(linear, "W", (n + m, n + m))),
        ("F(x) = R^{1/2} Q J_-^{-1} x", linear.F_latex(x)),
    ]
    return DiscreteModel(
        scheme=NAME, system=system, step=h, inputs=tuple(u), J_minus=Jm, J_plus=Jp,
        det_J_minus=linear.det_J_minus,
        next_state=FROM_MATRICES, output=FROM_MATRICES, dissipation=FROM_MATRICES, manifold_map=FROM_MATRICES,
        factor=factor, linear=linear, equations=equations, proposition_4=True)
