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
    LinearMaps,
    exact_inverse,
    factor_rows,
    forms_latex,
    input_symbols,
    j_minus_plus,
    latex_matrix,
    midpoint_coordinates,
)
from phverify.core.errors import UnsupportedError
from phverify.core.factor import dissipation_factor
from phverify.core.model import PHSystem
from phverify.core.qq import mul_qq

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
    B, Q, R, n, m = system.B, system.Q, system.R, system.n, system.m
    inv, det = exact_inverse(Jm)
    A = 2 * inv - sp.eye(n)                                           # J_-^{-1} J_+ = 2 J_-^{-1} - I
    Bd = h * mul_qq(inv, B)
    QJi = mul_qq(Q, inv)
    Cy = mul_qq(B.T, QJi)
    Dy = h / 2 * mul_qq(Cy, B)
    P = mul_qq(QJi, sp.Matrix.hstack(2 * sp.eye(n), h * B))          # Q J_-^{-1} [2I, hB]
    W = h / 4 * mul_qq(P.T, R, P)
    factor = dissipation_factor(system)
    Fx, normal, scales = factor_rows(factor, QJi)
    linear = LinearMaps(A, Bd, Cy, Dy, W, Fx, normal, det,
                        coordinates=Jm, coordinate_gram=mul_qq(Q, R, Q),   # F J_- = R^{1/2} Q
                         row_scales=scales,
                         step=midpoint_coordinates(system, h, Jm, Jp))
    x, u = system.x, sp.Matrix(input_symbols(m))
    z = sp.Matrix.vstack(x, u)
    equations = [
        ("J_-", latex_matrix(Jm)), ("J_+", latex_matrix(Jp)),
        ("x_{k+1} = J_-^{-1} J_+ x_k + h J_-^{-1} B u_k,\\ J_-^{-1}J_+", latex_matrix(A)),
        ("h J_-^{-1} B", latex_matrix(Bd)),
        ("y_k = \\tfrac12 B^\\top Q J_-^{-1}(2x_k + hBu_k)", forms_latex(sp.Matrix.hstack(Cy, Dy), z)),
        ("\\text{dissipated} = \\tfrac{h}{4}\\|R^{1/2}QJ_-^{-1}(2x_k+hBu_k)\\|^2",
         "z^\\top W z,\\ W = " + latex_matrix(W)),
        ("F(x) = R^{1/2} Q J_-^{-1} x", linear.F_latex(x)),
    ]
    return DiscreteModel(
        scheme=NAME, system=system, step=h, inputs=tuple(u), J_minus=Jm, J_plus=Jp,
        det_J_minus=det,
        next_state=FROM_MATRICES, output=FROM_MATRICES, dissipation=FROM_MATRICES, manifold_map=FROM_MATRICES,
        factor=factor, linear=linear, equations=equations, proposition_4=True)
