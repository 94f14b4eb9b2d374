"""The Euler methods for linear pH systems, negative controls. Explicit Euler: x_{k+1} = x_k + h (A x_k + B u_k)
with A = (J - R) Q, the output y_k = B^T Q x_k of the left end point, l = h u_k^T y_k and the
dissipation d = h ||R^{1/2} Q x_k||^2 of the continuous-time balance at x_k. Then

    H(x_{k+1}) - H(x_k) - l + d = (h^2 / 2) ||A x_k + B u_k||_Q^2,

which vanishes only where A x + B u = 0: the scheme has no discrete energy balance, and phverify
must say so with a counterexample (the energy-balance finding fails, exactly) and decide the rest
on the supply minus the stored energy, not on d. M = ker R^{1/2} Q.
"""
from __future__ import annotations

import sympy as sp

from phverify.core.discrete import FROM_MATRICES, DiscreteModel, LinearMaps, forms_latex, input_symbols, latex_matrix
from phverify.core.errors import UnsupportedError
from phverify.core.factor import dissipation_factor, factor_times
from phverify.core.model import PHSystem
from phverify.core.qq import inverse_det_qq, mul_qq
from phverify.schemes.linear import linear_model, linear_only, refuse

NAME = "euler"


def supports(system: PHSystem) -> str | None:
    return linear_only(system, "the explicit Euler control (euler)")


def discretize(system: PHSystem, h: sp.Rational, gradient: str = "mean") -> DiscreteModel:
    refuse(supports(system))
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
    equations = [("x_{k+1} = (I + h(J - R)Q) x_k + h B u_k,\\ I + h(J-R)Q", latex_matrix(A)),
                 ("y_k = B^\\top Q x_k", forms_latex(sp.Matrix.hstack(Cy, Dy), z)),
                 ("\\text{dissipated} = h\\|R^{1/2} Q x_k\\|^2", "z^\\top W z,\\ W = " + latex_matrix(W))]
    return DiscreteModel(
        scheme=NAME, system=system, step=h, inputs=tuple(u), J_minus=eye, J_plus=A, det_J_minus=sp.Integer(1),
        next_state=FROM_MATRICES, output=FROM_MATRICES, dissipation=FROM_MATRICES,
        manifold_map=FROM_MATRICES, factor=factor, linear=linear, equations=equations, F_text="R^(1/2) Q",
        covered_by_theorem_9=False,
        known_failures={"energy_balance": "explicit Euler: H(x+) - H(x) - l + d = (h^2/2)||A x + B u||_Q^2 "
                                          "(its own construction, see phverify.schemes.euler)"})


class SymplecticEuler:
    """The symplectic (partitioned) Euler method, the second negative control (Hairer, Lubich & Wanner,
    Geometric Numerical Integration, Theorem VI.3.3): with x = (x_1, x_2), x_1 the first ``positions``
    states and A = (J - R) Q in the same blocks, implicit Euler in x_1 and explicit Euler in x_2,

        x_1+ = x_1 + h (A_11 x_1+ + A_12 x_2 + B_1 u),   x_2+ = x_2 + h (A_21 x_1+ + A_22 x_2 + B_2 u),

    i.e. x+ - x = h (A x# + B u) at the point x# = (x_1+, x_2). The output y = B^T Q x#, l = h u^T y
    and d = h ||R^{1/2} Q x#||^2 are the continuous-time balance at x#, and then

        H(x+) - H(x) - l + d = (1/2) D^T Q diag(-I, I) D,   D = x+ - x,

    an indefinite form that is not zero in general: no discrete energy balance. The step is well
    defined when I - h A_11 is invertible (J_- = diag(I - h A_11, I)). The built-in ``symplectic_euler``
    splits at positions = n // 2 (positions first, as in q, p coordinates); another split is a scheme
    object of its own, ``SymplecticEuler(k)``, given as ``--scheme module:object``."""

    def __init__(self, positions: int | None = None):
        self.positions = positions
        self.NAME = "symplectic_euler" if positions is None else f"symplectic_euler_{positions}"

    def split(self, system: PHSystem) -> int:
        return system.n // 2 if self.positions is None else self.positions

    def supports(self, system: PHSystem) -> str | None:
        reason = linear_only(system, "the symplectic Euler control (symplectic_euler)")
        if reason is None and not 0 < self.split(system) < system.n:
            return (f"symplectic Euler needs a split 0 < positions < n; positions = {self.split(system)} "
                    f"with n = {system.n}")
        return reason

    def discretize(self, system: PHSystem, h: sp.Rational, gradient: str = "mean") -> DiscreteModel:
        refuse(self.supports(system))
        n, m, k = system.n, system.m, self.split(system)
        A = mul_qq(system.J - system.R, system.Q)
        B, Q, R = system.B, system.Q, system.R
        lhs = sp.eye(k) - h * A[:k, :k]
        try:
            inverse, _ = inverse_det_qq(lhs)
        except ZeroDivisionError:      # A_11 is no pH block: I - h A_11 can be singular
            raise UnsupportedError(f"symplectic Euler's step is not defined: I - h A_11 is singular at h = {h}",
                                   "use another step h or another split") from None
        # x_1+ = P z with z = (x, u); x# = (x_1+, x_2) = E z; x+ = x + h (A E z + B u)
        P = inverse * sp.Matrix.hstack(sp.eye(k), h * A[:k, k:], h * B[:k, :])
        E = sp.Matrix.vstack(P, sp.Matrix.hstack(sp.zeros(n - k, k), sp.eye(n - k), sp.zeros(n - k, m)))
        step = sp.Matrix.hstack(sp.eye(n), sp.zeros(n, m)) + h * (mul_qq(A, E) + sp.Matrix.hstack(sp.zeros(n, n), B))
        output = mul_qq(B.T, Q, E)
        W = h * mul_qq(E.T, Q, R, Q, E)
        J_minus = sp.diag(lhs, sp.eye(n - k))
        equations = [(f"x^\\sharp = (x_{{1,k+1}}, x_{{2,k}}),\\ x_{{k+1}} = x_k + h(A x^\\sharp + B u_k),\\ "
                      f"\\text{{positions }} x_1 = (x_1..x_{k})", latex_matrix(step)),
                     ("y_k = B^\\top Q x^\\sharp", latex_matrix(output)),
                     ("\\text{dissipated} = h\\|R^{1/2} Q x^\\sharp\\|^2", "z^\\top W z,\\ W = " + latex_matrix(W))]
        return linear_model(
            system, h, self.NAME, step[:, :n], step[:, n:], output[:, :n], output[:, n:], W, J_minus=J_minus,
            equations=equations, covered_by_theorem_9=False,
            known_failures={"energy_balance": "symplectic Euler: H(x+) - H(x) - l + d = (1/2) D^T Q diag(-I, I) D, "
                                              "D = x+ - x (its own construction, see phverify.schemes.euler)"})


SYMPLECTIC = SymplecticEuler()
