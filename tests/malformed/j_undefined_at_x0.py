"""J contains 1/x1 and x0 has x1 = 0."""
import sympy as sp

import phverify

x1, x2 = sp.symbols("x1 x2")

system = phverify.PHSystem(
    states=(x1, x2),
    J=[[0, 1 / x1], [-1 / x1, 0]],
    R=[[1, 0], [0, 0]],
    Q=[[1, 0], [0, 1]],
    B=[[1], [0]],
)

problem = phverify.TransitionProblem(x0=(0, 1), xN=(1, 1), u_max=10)
