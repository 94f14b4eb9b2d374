"""A linear scheme's DiscreteModel from its exact matrices: the one constructor a scheme of one's
own needs (the plugin protocol, README "Schemes of your own").

Given x+ = A x + Bd u, the output y = Cy x + Dy u (so l = h u^T y) and the dissipation
d(x, u) = z^T W z, z = (x, u), this builds everything the properties read: the symbolic maps, the
conservative manifold M = {x : d(x, 0) = 0} = ker W_xx with an exact rational normal basis, F with
d(x, 0) = h ||F(x)||^2 (from the exact LDL^T of W_xx / h) and F^T F = W_xx / h exactly. Whether the
energy balance H(x+) - H(x) = l - d holds is for the energy-balance check to decide, not assumed.
"""
from __future__ import annotations

import sympy as sp

from phverify.core.discrete import FROM_MATRICES, DiscreteModel, LinearMaps, input_symbols, latex_matrix
from phverify.core.errors import DeclarationError, UnsupportedError
from phverify.core.factor import dissipation_factor, pivoted_ldl
from phverify.core.model import PHSystem
from phverify.core.qq import det_qq, is_rational_matrix, row_basis_qq, to_exact


def refuse(reason: str | None) -> None:
    """Raise the refusal of a scheme whose ``supports`` gave ``reason`` (None: nothing to refuse); the
    advice is the DDR, which analyses every pH system phverify accepts."""
    if reason:
        raise UnsupportedError(reason, "analyse this system with the DDR scheme")


def linear_only(system: PHSystem, scheme: str) -> str | None:
    """``supports`` of a scheme written for linear pH systems: None, or why not."""
    if not system.is_quadratic or not system.is_linear:
        return f"{scheme} is implemented for linear pH systems (quadratic H, constant J, R)"
    return None


def _exact(name: str, M, rows: int, cols: int) -> sp.Matrix:
    M = sp.Matrix(M).applyfunc(to_exact)
    if M.shape != (rows, cols):
        raise DeclarationError(f"the scheme's {name} is {M.rows}x{M.cols}, not {rows}x{cols}",
                               f"return {name} with shape {rows}x{cols}")
    if not is_rational_matrix(M):
        raise DeclarationError(f"the scheme's {name} has non-rational entries", "give exact rational matrices")
    return M


def linear_model(system: PHSystem, h: sp.Rational, name: str, A, Bd, Cy, Dy, W, J_minus=None,
                 equations=(), **facts) -> DiscreteModel:
    """The DiscreteModel of a linear scheme ``name`` from exact rational matrices (see the module
    docstring). ``J_minus``: the matrix whose invertibility makes the step well defined (default
    the identity: an explicit scheme). ``facts``: DiscreteModel fields such as
    ``covered_by_theorem_9=False`` or ``known_failures``."""
    n, m = system.n, system.m
    A, Bd = _exact("A", A, n, n), _exact("Bd", Bd, n, m)
    Cy, Dy = _exact("Cy", Cy, m, n), _exact("Dy", Dy, m, m)
    W = _exact("W", W, n + m, n + m)
    W = (W + W.T) / 2
    J_minus = sp.eye(n) if J_minus is None else _exact("J_minus", J_minus, n, n)
    Wxx = W[:n, :n]
    D, L = pivoted_ldl(Wxx / h) if not Wxx.is_zero_matrix else ([], [])
    Fx = sp.Matrix.vstack(*[sp.sqrt(d) * l.T for d, l in zip(D, L)]) if D else sp.zeros(0, n)
    normal = row_basis_qq(Wxx) if not Wxx.is_zero_matrix else sp.zeros(0, n)
    det = det_qq(J_minus)
    # F^T F from the decomposition itself: equal to W_xx / h exactly iff W_xx is PSD, so the manifold
    # check (d(x, 0) = h||F(x)||^2) refuses a W_xx that is not
    gram = sum((d * l * l.T for d, l in zip(D, L)), sp.zeros(n, n))
    linear = LinearMaps(A, Bd, Cy, Dy, W, Fx, normal, det, gram=gram)
    u = sp.Matrix(input_symbols(m))
    shown = list(equations) or [("x_{k+1} = A x_k + B_d u_k,\\ A", latex_matrix(A)), ("B_d", latex_matrix(Bd)),
                                ("\\text{dissipated} = z^\\top W z,\\ W", latex_matrix(W))]
    facts.setdefault("F_text", "the factor F of W_xx / h (d(x, 0) = h ||F x||^2)")
    return DiscreteModel(
        scheme=name, system=system, step=h, inputs=tuple(u), J_minus=J_minus, J_plus=A * J_minus, det_J_minus=det,
        next_state=FROM_MATRICES, output=FROM_MATRICES, dissipation=FROM_MATRICES, manifold_map=FROM_MATRICES,
        factor=dissipation_factor(system), linear=linear, equations=shown, **facts)
