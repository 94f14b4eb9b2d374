"""Gauss–Legendre collocation with s = 2 stages (order 4) for linear pH systems,
x' = A x + B u with A = (J - R) Q and the input held over the step (as the midpoint rule does).

Collocation: p is the quadratic with p(0) = x_k and p'(c_i) = A p(c_i) + B u at the Gauss nodes
c_i = 1/2 -+ sqrt(3)/6; x_{k+1} = p(1). Written around the midpoint, p(1/2 + s) = P0 + P1 s + P2 s^2,
the two collocation conditions and p(0) = x_k give, with Y = P0 + P2/12 (the Gauss-weighted mean of
the stage values X_i = p(c_i)) and D = I - hA/2 + h^2 A^2/12, N = I + hA/2 + h^2 A^2/12:

    D Y = x_k + h (I/2 - hA/12) B u,   P1 = h (A Y + B u),   P2 = (h/2) A P1,
    x_{k+1} = D^{-1} (N x_k + h B u)        (the (2,2) Padé approximant of e^{hA}),

all rational: the square roots of the nodes cancel in every symmetric expression of the stages.

Energy balance (for quadratic H the Gauss method conserves quadratic forms, Cooper 1987):
H(x_{k+1}) - H(x_k) = h sum_i b_i (Q X_i)^T (A X_i + B u) = l - d with the collocated output of the
discrete-time pH formulation of collocation schemes (Kotyczka & Lefèvre 2019)

    y_k = B^T Q Y,   l = h u^T y_k,
    d = h sum_i b_i ||R^{1/2} Q X_i||^2 = h ( ||R^{1/2} Q Y||^2 + (1/12) ||R^{1/2} Q P1||^2 ),

using X_{1,2} = (P0 + P2/12) -+ (sqrt(3)/6) P1. The conservative manifold is M = {x : d(x, 0) = 0}
= ker R^{1/2} Q D^{-1} ∩ ker R^{1/2} Q A D^{-1}; F(x) = [R^{1/2} Q D^{-1}; (h/sqrt 12) R^{1/2} Q A D^{-1}] x
with d(x, 0) = h ||F(x)||^2. Whether the scheme keeps strict dissipativity is decided exactly by
the Schur complement of d (phverify.certify.linear_decision): an outcome, not an assumption.
"""
from __future__ import annotations

import sympy as sp

from phverify.core.discrete import (
    FROM_MATRICES,
    DiscreteModel,
    LinearMaps,
    exact_inverse,
    forms_latex,
    input_symbols,
    latex_matrix,
)
from phverify.core.factor import dissipation_factor, factor_times
from phverify.core.model import PHSystem
from phverify.core.qq import mul_qq, row_basis_qq
from phverify.schemes.linear import linear_only, refuse

NAME = "gauss2"


def supports(system: PHSystem) -> str | None:
    """None when the scheme applies (quadratic H, constant J and R), else the reason."""
    return linear_only(system, "Gauss–Legendre collocation (gauss2)")


def discretize(system: PHSystem, h: sp.Rational, gradient: str = "mean") -> DiscreteModel:
    refuse(supports(system))
    B, Q, R, n, m = system.B, system.Q, system.R, system.n, system.m
    A = mul_qq(system.J - R, Q)
    A2 = mul_qq(A, A)
    eye = sp.eye(n)
    D = eye - h / 2 * A + h**2 / 12 * A2
    Np = eye + h / 2 * A + h**2 / 12 * A2
    Dinv, det = exact_inverse(D)
    Ad = mul_qq(Dinv, Np)
    Bd = h * mul_qq(Dinv, B)
    # Y = Yx x + Yu u and P1 = Px x + Pu u, as maps of z = (x, u)
    Y = sp.Matrix.hstack(Dinv, h * mul_qq(Dinv, eye / 2 - h / 12 * A, B))
    P1 = h * (mul_qq(A, Y) + sp.Matrix.hstack(sp.zeros(n, n), B))
    QY, QP = mul_qq(Q, Y), mul_qq(Q, P1)
    Cy = mul_qq(B.T, QY[:, :n])
    Dy = mul_qq(B.T, QY[:, n:])
    W = h * (mul_qq(QY.T, R, QY) + mul_qq(QP.T, R, QP) / 12)
    factor = dissipation_factor(system)
    F_mean, _ = factor_times(factor, mul_qq(Q, Dinv))
    F_slope, _ = factor_times(factor, mul_qq(Q, A, Dinv))
    Fx = sp.Matrix.vstack(F_mean, h / sp.sqrt(12) * F_slope)
    normal = row_basis_qq(sp.Matrix.vstack(mul_qq(R, Q, Dinv), mul_qq(R, Q, A, Dinv)))
    gram = W[:n, :n] / h                                            # F^T F, exactly
    linear = LinearMaps(Ad, Bd, Cy, Dy, W, Fx, normal, det, gram=gram)
    x, u = system.x, sp.Matrix(input_symbols(m))
    z = sp.Matrix.vstack(x, u)
    equations = [
        ("D = I - \\tfrac{h}{2}A + \\tfrac{h^2}{12}A^2,\\ A = (J - R)Q", latex_matrix(D)),
        ("x_{k+1} = D^{-1}(I + \\tfrac{h}{2}A + \\tfrac{h^2}{12}A^2) x_k + h D^{-1} B u_k,\\ "
         "D^{-1}(I + \\tfrac{h}{2}A + \\tfrac{h^2}{12}A^2)", latex_matrix(Ad)),
        ("h D^{-1} B", latex_matrix(Bd)),
        ("y_k = B^\\top Q Y,\\ Y = \\textstyle\\sum_i b_i X_i", forms_latex(sp.Matrix.hstack(Cy, Dy), z)),
        ("\\text{dissipated} = h\\textstyle\\sum_i b_i \\|R^{1/2} Q X_i\\|^2", "z^\\top W z,\\ W = " + latex_matrix(W)),
    ]
    return DiscreteModel(
        scheme=NAME, system=system, step=h, inputs=tuple(u), J_minus=D, J_plus=Np, det_J_minus=det,
        next_state=FROM_MATRICES, output=FROM_MATRICES, dissipation=FROM_MATRICES, manifold_map=FROM_MATRICES,
        factor=factor,
        linear=linear, equations=equations, F_text="[R^(1/2) Q D^(-1); (h/sqrt 12) R^(1/2) Q A D^(-1)]",
        covered_by_theorem_9=False)
