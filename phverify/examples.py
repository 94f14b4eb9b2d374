"""Generators of standard pH systems (used by cases, tests and benchmarks)."""
from __future__ import annotations

import sympy as sp

from phverify.core.model import PHSystem


def mass_spring_damper_chain(masses: int, mass=1, spring=1, damper=sp.Rational(1, 2), wall: bool = False) -> PHSystem:
    """A chain of ``masses`` equal masses joined by springs and dampers, the first mass
    actuated by a force. State (p_1..p_M, q_1..q_{M-1}): momenta and spring elongations
    q_i = position_{i+1} - position_i; n = 2M - 1 states. With ``wall=True`` the first
    mass is also tied to a wall by a spring (elongation q_0 = its position): n = 2M.

    H = sum p_i^2 / (2 mass) + sum spring q_i^2 / 2; damper i acts on the relative
    velocity of masses i and i+1, so R couples momenta only (rank M - 1).
    """
    M = masses
    n = 2 * M - 1
    states = sp.symbols(f"p1:{M + 1}") + sp.symbols(f"q1:{M}")
    J = sp.zeros(n, n)
    R = sp.zeros(n, n)
    for i in range(M - 1):           # spring i between mass i and i+1: q_i' = v_{i+1} - v_i
        qi = M + i
        J[qi, i + 1], J[qi, i] = 1, -1
        J[i + 1, qi], J[i, qi] = -1, 1
        for a, b, s in ((i, i, 1), (i + 1, i + 1, 1), (i, i + 1, -1), (i + 1, i, -1)):
            R[a, b] += s * damper
    Q = sp.zeros(n, n)
    for i, value in enumerate([sp.Integer(1) / mass] * M + [spring] * (M - 1)):
        Q[i, i] = value
    if wall:                          # q_0' = v_1, and the wall spring pushes back on mass 1
        J = J.row_insert(n, sp.zeros(1, n)).col_insert(n, sp.zeros(n + 1, 1))
        J[n, 0], J[0, n] = 1, -1
        R = R.row_insert(n, sp.zeros(1, n)).col_insert(n, sp.zeros(n + 1, 1))
        Q = Q.row_join(sp.zeros(n, 1)).col_join(sp.zeros(1, n + 1))
        Q[n, n] = spring
        states = states + (sp.Symbol("q0"),)
        n += 1
    B = sp.zeros(n, 1)
    B[0, 0] = 1
    label = f"mass-spring-damper chain, {M} masses" + (" and a wall" if wall else "")
    return PHSystem(states=states, J=J, R=R, B=B, Q=Q, name=label)
