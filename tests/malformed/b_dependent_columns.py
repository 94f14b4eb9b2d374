"""Example 2 with B = [[1, 1], [0, 0]]: the two inputs act on the same state."""
import sympy as sp

import phverify

x1, x2 = sp.symbols("x1 x2")

system = phverify.PHSystem(
    states=(x1, x2),
    J=[[0, 1], [-1, 0]],
    R=[[(4 * (x1**2 + x2**2) + 1) ** 2 / 4, 0], [0, 0]],
    Q=[[2, 0], [0, 1]],
    B=[[1, 1], [0, 0]],
)

problem = phverify.TransitionProblem(x0=(2, 1), xN=(1, 1), u_max=50, horizons=(10, 20))
