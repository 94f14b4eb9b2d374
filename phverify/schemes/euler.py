"""The explicit Euler method for linear pH systems, a negative control: x_{k+1} = x_k + h (A x_k + B u_k)
with A = (J - R) Q, the output y_k = B^T Q x_k of the left end point, l = h u_k^T y_k and the
dissipation d = h ||R^{1/2} Q x_k||^2 of the continuous-time balance at x_k. Then

    H(x_{k+1}) - H(x_k) - l + d = (h^2 / 2) ||A x_k + B u_k||_Q^2,

which vanishes only where A x + B u = 0: the scheme has no discrete energy balance, and phverify
must say so with a counterexample (the energy-balance finding fails, exactly) and decide the rest
on the supply minus the stored energy, not on d. M = ker R^{1/2} Q.
"""
from __future__ import annotations

import sympy as sp

from phverify.core.discrete import DiscreteModel, LinearMaps, input_symbols, latex_matrix
from phverify.core.errors import UnsupportedError
from phverify.core.factor import dissipation_factor, factor_times
from phverify.core.model import PHSystem
from phverify.core.qq import linear_forms, mul_qq, quadratic_form
from phverify.schemes.linear import linear_only

NAME = "euler"


def supports(system: PHSystem) -> str | None:
    return linear_only(system, "the explicit Euler control (euler)")


def discretize(system: PHSystem, h: sp.Rational, gradient: str = "mean") -> DiscreteModel:
    reason = supports(system)
    if reason:
        raise UnsupportedError(reason, "analyse this system with the DDR scheme")
    B, Q, R, n, m = system.B, system.Q, system.R, system.n, system.m
    eye = sp.eye(n)
    A = eye + h * mul_qq(system.J - R, Q)
    Bd = h * B
    Cy, Dy = mul_qq(B.T, Q), sp.zeros(m, m)
    W = sp.diag(h * mul_qq(Q, R, Q), sp.zeros(m, m))
    factor = dissipation_factor(system)
    Fx, normal = factor_times(factor, Q)
    linear = LinearMaps(A, Bd, Cy, Dy, W, Fx, normal, sp.Integer(1))
    x, u = system.x, sp.Matrix(input_symbols(m))
    z = sp.Matrix.vstack(x, u)
    output = linear_forms(sp.Matrix.hstack(Cy, Dy), z)
    equations = [("x_{k+1} = (I + h(J - R)Q) x_k + h B u_k,\\ I + h(J-R)Q", latex_matrix(A)),
                 ("y_k = B^\\top Q x_k", latex_matrix(output)),
                 ("\\text{dissipated} = h\\|R^{1/2} Q x_k\\|^2", "z^\\top W z,\\ W = " + latex_matrix(W))]
    return DiscreteModel(
        scheme=NAME, system=system, step=h, inputs=tuple(u), J_minus=eye, J_plus=A, det_J_minus=sp.Integer(1),
        next_state=linear_forms(sp.Matrix.hstack(A, Bd), z), output=output, dissipation=quadratic_form(W, z),
        manifold_map=linear_forms(Fx, x), factor=factor, linear=linear, equations=equations, F_text="R^(1/2) Q",
        covered_by_theorem_9=False,
        known_failures={"energy_balance": "explicit Euler: H(x+) - H(x) - l + d = (h^2/2)||A x + B u||_Q^2 "
                                          "(its own construction, see phverify.schemes.euler)"})
