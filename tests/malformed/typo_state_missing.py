"""Typo: a 3-state system whose states lists only x1, x2."""
import sympy as sp

import phverify

x1, x2 = sp.symbols("x1 x2")
x3 = sp.Symbol("x3")

system = phverify.PHSystem(
    states=(x1, x2),
    J=[[0, 1, 0], [-1, 0, 1], [0, -1, 0]],
    R=[[1, 0, 0], [0, 0, 0], [0, 0, 0]],
    Q=[[1, 0, 0], [0, 1, 0], [0, 0, 1]],
    B=[[1], [0], [0]],
)
